"""A display table (``tables.*_display``: every cell already text) as Markdown or LaTeX, through pandas.

``markdown_table`` is ``DataFrame.to_markdown`` (tabulate's GitHub format), ``latex_table``
is ``Styler.to_latex`` (booktabs rules). Both show a missing cell as ``n/a`` and leave the
cells' text as it is (no number parsing: ``.050`` stays ``.050``); only what the format
would read as markup is escaped.
"""

from __future__ import annotations

import re

import pandas as pd

from analysis.formats import MISSING

__all__ = ["markdown_table", "markdown_text", "latex_table", "tex_escape"]

# What would end a Markdown table's cell or start emphasis.
_MARKDOWN = str.maketrans({"\\": "\\\\", "|": r"\|", "*": r"\*"})
# What a Markdown viewer would take for raw HTML (CommonMark: ``<`` before a letter, ``/``, ``!``
# or ``?``) or an entity: escaped, so user text (an item's label) reads as text, as in report.html.
# ``<.001`` and ``A & B`` stay as they are.
_HTML_START = re.compile(r"<(?=[A-Za-z/!?])|&(?=#?\w+;)")
# LaTeX's special characters, and the symbols the tables use that need math mode (or a
# Unicode engine): the report's p values (<.001), mean±sd, ε (GG), α, SD².
_TEX = str.maketrans(
    {
        "\\": r"\textbackslash{}",
        "&": r"\&",
        "%": r"\%",
        "$": r"\$",
        "#": r"\#",
        "_": r"\_",
        "{": r"\{",
        "}": r"\}",
        "~": r"\textasciitilde{}",
        "^": r"\textasciicircum{}",
        "<": "$<$",
        ">": "$>$",
        "±": r"$\pm$",
        "ε": r"$\varepsilon$",
        "α": r"$\alpha$",
        "²": "$^2$",
    }
)


def _text(value: object) -> str:
    return MISSING if value is None or (not isinstance(value, str) and pd.isna(value)) else str(value)


def markdown_text(text: object) -> str:
    """``text`` for Markdown: whatever would be read as HTML (a tag, an entity) escaped."""
    return _HTML_START.sub(lambda m: "&lt;" if m.group() == "<" else "&amp;", str(text))


def markdown_table(df: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table of ``df``'s cells as text (``|``, ``*`` and HTML escaped)."""
    cells = df.map(lambda v: markdown_text(_text(v).translate(_MARKDOWN)))
    cells.columns = [markdown_text(str(c).translate(_MARKDOWN)) for c in df.columns]
    return cells.to_markdown(index=False, tablefmt="github", disable_numparse=True) + "\n"


def tex_escape(text: str) -> str:
    """``text`` for LaTeX: its special characters escaped, ``<``, ``±``, ``ε``, ``α``, ``²`` in math."""
    return text.translate(_TEX)


def latex_table(df: pd.DataFrame, *, caption: str, label: str) -> str:
    """A booktabs ``table`` float of ``df`` (first column left, the others right), every text escaped."""
    styler = (
        df.style.hide(axis="index")
        .format(lambda v: tex_escape(_text(v)))
        .format_index(lambda v: tex_escape(str(v)), axis="columns")
    )
    return styler.to_latex(
        caption=tex_escape(caption),
        label=label,
        position="t",
        position_float="centering",
        hrules=True,
        column_format="l" + "r" * (len(df.columns) - 1),
    )
