"""The report's renderings: its blocks through the jinja2 templates ``templates/report.{html,md}``.

The report is built as a list of ``Block`` (headings, paragraphs, tables, figures); the
templates lay them out, and escape the HTML. A table's cells are text as the tables module
formatted them; a column of numbers gets class ``num`` (never wraps, set right). The user
study's paragraphs are a template too: ``prose`` fills one of ``templates/user_study.txt`` in.
"""

from __future__ import annotations

import base64
import functools
import re
from dataclasses import dataclass
from pathlib import Path

import jinja2
import pandas as pd

from analysis import tables, writers
from study.store.files import private_open

__all__ = ["Block", "TableView", "table_view", "render_report", "prose"]

PROSE = "user_study.txt"  # the user study's paragraphs, one macro each


@dataclass(frozen=True)
class Block:
    """One piece of the report: ``kind`` is h1, h2, h3, p, table (``df``) or img (``text`` = stem)."""

    kind: str
    text: str = ""
    df: pd.DataFrame | None = None


@dataclass(frozen=True)
class TableView:
    """A table as the templates show it: header texts, and rows of (cell text, is a number)."""

    headers: tuple[str, ...]
    rows: tuple[tuple[tuple[str, bool], ...], ...]


# A cell of numbers (a statistic, an interval, M (SD), mean±sd, <.001, n/a) is kept on one line.
_NUMBERS = re.compile(r"(?:[-+<]?\.?\d[\d.]*|n/a|[\s,\[\]()±])+")


def table_view(df: pd.DataFrame) -> TableView:
    """``df``'s cells as text (missing as ``n/a``), each column marked a column of numbers or not.

    A column is of numbers when every cell is a statistic, an interval ``[low, high]``,
    ``M (SD)``, ``mean±sd``, a p value or ``n/a``.
    """
    text = [["n/a" if pd.isna(v) else str(v) for v in row] for row in df.itertuples(index=False)]
    numeric = [bool(text) and all(_NUMBERS.fullmatch(row[k]) for row in text) for k in range(len(df.columns))]
    rows = tuple(tuple(zip(row, numeric, strict=True)) for row in text)
    return TableView(tuple(str(c) for c in df.columns), rows)


@functools.cache
def _environment() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("analysis", "templates"),
        autoescape=jinja2.select_autoescape(["html"]),
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        undefined=jinja2.StrictUndefined,
    )
    env.filters["md"] = writers.markdown_text  # report.md's user text, escaped as report.html's
    return env


def prose(macro: str, /, **values: object) -> str:
    """The paragraph ``macro`` (a macro of ``templates/user_study.txt``) with ``values`` filled in."""
    return str(getattr(_environment().get_template(PROSE).module, macro)(**values))


def _view(block: Block, out: Path) -> dict[str, object]:
    view: dict[str, object] = {"kind": block.kind, "text": block.text}
    if block.kind == "table" and block.df is not None:
        view |= {"table": table_view(block.df), "markdown": writers.markdown_table(block.df)}
    elif block.kind == "img":
        view["image"] = base64.b64encode((out / f"{block.text}.png").read_bytes()).decode("ascii")
    return view


def render_report(blocks: list[Block], out: Path, *, simulated: bool) -> Path:
    """Write ``report.md`` and a self-contained ``report.html`` (figures embedded) into ``out``; the HTML.

    With ``simulated`` both open with the SIMULATED DATA banner.
    """
    views = [_view(b, out) for b in blocks if b.kind != "table" or b.df is not None]
    env = _environment()
    path = out / "report.html"
    for name in ("report.md", "report.html"):
        text = env.get_template(name).render(blocks=views, simulated=simulated, banner=tables.BANNER)
        with private_open(out / name, "w", encoding="utf-8") as fh:
            fh.write(text)
    return path
