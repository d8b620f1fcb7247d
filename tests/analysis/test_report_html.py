"""The report as a paper's supplement (issue 12, item 12), read back from its HTML.

The HTML is parsed with the standard library's parser: tables (headers, cells and their
classes), paragraphs, headings and the style sheet.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from html.parser import HTMLParser

import pandas as pd
import pytest
from typer.testing import CliRunner

from analysis.figures import fig8
from analysis.formats import format_ci, format_dof, format_p, format_stat, star_legend, stars
from analysis.report import write_report
from analysis.stats import within_subjects
from study.cli import app


@dataclass
class Table:
    headers: list[str] = field(default_factory=list)
    rows: list[list[tuple[str, str]]] = field(default_factory=list)  # (text, class) per cell

    def column(self, name: str) -> list[tuple[str, str]]:
        k = self.headers.index(name)
        return [row[k] for row in self.rows]


class Page(HTMLParser):
    """Tables, paragraphs, headings and the <style> text of a report."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.tables: list[Table] = []
        self.paragraphs: list[str] = []
        self.headings: list[str] = []
        self.style = ""
        self._tag: str | None = None
        self._cls = ""
        self._text = ""
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        if tag == "table":
            self.tables.append(Table())
        elif tag == "tr" and self.tables:
            self.tables[-1].rows.append([])
        if tag in {"th", "td", "p", "h1", "h2", "h3", "style"}:
            self._tag, self._cls, self._text = tag, dict(attrs).get("class") or "", ""

    def handle_data(self, data):
        if self._tag:
            self._text += data

    def handle_endtag(self, tag):
        if tag == "tr" and self.tables and not self.tables[-1].rows[-1]:
            self.tables[-1].rows.pop()  # the header row
        if tag != self._tag:
            return
        if tag == "th":
            self.tables[-1].headers.append(self._text)
        elif tag == "td":
            self.tables[-1].rows[-1].append((self._text, self._cls))
        elif tag == "p":
            self.paragraphs.append(self._text)
        elif tag == "style":
            self.style = self._text
        else:
            self.headings.append(self._text)
        self._tag = None

    def table_with(self, header: str) -> Table:
        return next(t for t in self.tables if header in t.headers)


ROUNDS = pd.DataFrame(
    {
        "participant": ["SIM001", "SIM001", "SIM002", "SIM002", "SIM002"],
        "condition": ["imitated", "self_learned", "imitated", "self_learned", "imitated"],
        "score_haru": [3, 1, 2, 2, 0],
        "score_human": [1, 3, 3, 1, 0],
        "status": ["complete", "complete", "complete", "complete", "interrupted"],
    }
)


@pytest.fixture(scope="module")
def responses(synth) -> pd.DataFrame:
    return synth.responses()


@pytest.fixture(scope="module")
def out(synth, responses, design, tmp_path_factory):
    """One report without and one with --holm (each takes seconds: written once for the module)."""
    root = tmp_path_factory.mktemp("report")
    sessions = synth.sessions(responses)
    write_report(responses, sessions, root / "plain", design=design, rounds_df=ROUNDS)
    write_report(responses, sessions, root / "holm", design=design, holm=True)
    return root


@pytest.fixture(scope="module")
def page(out) -> Page:
    return Page((out / "plain" / "report.html").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def holm_page(out) -> Page:
    return Page((out / "holm" / "report.html").read_text(encoding="utf-8"))


def _key(page: Page) -> dict[str, str]:
    key = page.table_with("Abbreviation")
    meaning = dict(
        zip((t for t, _ in key.column("Abbreviation")), (t for t, _ in key.column("Meaning")), strict=True)
    )
    return {part: text for names, text in meaning.items() for part in names.split(", ")}


def test_formats_one_rule_for_every_number():
    assert [format_p(p) for p in (0.0004, 0.001, 0.0156, 0.5, 1.0, float("nan"))] == [
        "<.001",
        ".001",
        ".016",
        ".500",
        "1.000",
        "n/a",
    ]
    assert [format_stat(x) for x in (1.005, -0.5, 10, None)] == ["1.00", "-0.50", "10.00", "n/a"]
    assert (format_dof(17.0), format_dof(16.4), format_ci(-0.421, 1.4249)) == ("17", "16.40", "[-0.42, 1.42]")


@pytest.mark.slow
def test_the_key_explains_every_abbreviation_of_the_figures_and_tables(page, responses, design):
    key = _key(page)
    assert "Key to the abbreviations" in page.headings
    ticks = [
        t.get_text()
        for ax in fig8(responses, within_subjects(responses, design), design).axes
        for t in ax.get_xticklabels()
    ]
    assert ticks == ["Exp", "Int", "Ant", "Ami", "Won", "Ple", "Lik", "Sat"]
    shown = {
        "n",
        "M",
        "SD",
        "Diff",
        "95% CI",
        "t",
        "dof",
        "p",
        "d_z",
        "d_av",
        "Wilcoxon W",
        "Wilcoxon p",
        "α",
    }
    for name in [*ticks, *shown, "Q1", "*", "**", "***", "n.s."]:
        assert key.get(name), f"{name} is not explained in the key"
    assert key["Exp"] == "Expression" and "Cohen" in key["d_z"] and key["SD"] == "standard deviation"
    table2 = page.table_with("Diff [95% CI]")
    for header in (h for h in table2.headers if h not in key):  # every header's abbreviations
        for part in re.findall(r"\b(?:M|SD|Diff|CI|dof|d_z|d_av|W|n|t|p)\b", header):
            assert part in key or f"95% {part}" in key, header


def test_star_thresholds_are_defined_once_and_match_the_marks(page):
    legend = star_legend()
    assert legend == "* p < .05, ** p < .01, *** p < .001, n.s. p ≥ .05"
    captions = [p for p in page.paragraphs if p.startswith(("Fig 7", "Fig 8"))]
    assert len(captions) == 2 and all(f"Marks: {legend}" in c for c in captions)
    for mark, threshold in re.findall(r"(\*+) p < (\.\d+)", legend):  # the legend says what stars() does
        assert stars(float(threshold) * 0.99) == mark and stars(float(threshold)) != mark
    assert stars(0.05) == "n.s."


def test_uncorrected_tests_are_said_so_and_holm_says_it_corrects(page, holm_page):
    note = next(p for p in page.paragraphs if p.startswith("Table II"))
    assert "The 13 tests (11 items, 2 scales) are not corrected for multiple comparisons" in note
    assert "run haru analyze with --holm" in note
    holm_note = next(p for p in holm_page.paragraphs if p.startswith("Table II"))
    assert "not corrected" not in holm_note
    assert "p (Holm) is Holm-corrected for the 13 tests, within the 11 items and within the 2 scales" in (
        holm_note
    )
    assert "p (Holm)" in holm_page.table_with("Diff [95% CI]").headers
    assert all("p (Holm) of the" in p for p in holm_page.paragraphs if p.startswith(("Fig 7", "Fig 8")))
    assert _key(holm_page)["p (Holm)"].startswith("p value Holm-corrected")
    help_text = " ".join(CliRunner().invoke(app, ["analyze", "--help"], terminal_width=200).output.split())
    assert "--holm" in help_text  # the option the note points to exists


def test_game_scores_and_every_table_have_readable_column_names(page):
    game = page.table_with("Rounds")
    assert game.headers == ["Condition", "Rounds", "Haru's points M (SD)", "Participant's points M (SD)"]
    assert [t for t, _ in game.column("Condition")] == ["Imitated Haru", "Self-learned Haru"]
    assert [t for t, _ in game.column("Rounds")] == ["2", "2"]  # the interrupted round left out
    assert [t for t, _ in game.column("Haru's points M (SD)")] == ["2.50 (0.71)", "1.50 (0.71)"]
    alpha = page.table_with("α [95% CI]")
    assert [t for t, _ in alpha.column("Scale")][:2] == ["Game performance", "Game performance"]
    key = _key(page)
    for table in page.tables:
        for header in table.headers:
            assert header in key or not re.fullmatch(r"[a-z]+(_[a-z]+)+", header), header


def test_ci_cells_do_not_wrap(page):
    assert re.search(r"td\.num\{[^}]*white-space:nowrap", page.style)
    intervals = [
        cell for table in page.tables for h in table.headers if "CI" in h for cell in table.column(h)
    ]
    assert len(intervals) == 13 + 4 and all(cls == "num" for _, cls in intervals)
    assert all(re.fullmatch(r"-?\d+\.\d\d \[-?\d+\.\d\d, -?\d+\.\d\d\]", text) for text, _ in intervals)
    design = page.tables[0]  # the design summary's sentences still wrap
    assert any(cls == "" for row in design.rows for _, cls in row)


P_CELL = re.compile(r"<\.001|\.\d{3}|1\.000|n/a")
WHOLE = re.compile(r"\d+")
STAT = re.compile(r"-?\d+\.\d\d")


def test_one_number_format_across_the_report(page, out):
    checked = 0
    for table in page.tables:
        if "Abbreviation" in table.headers or "what" in table.headers:
            continue
        for k, header in enumerate(table.headers):
            for row in table.rows:
                text, cls = row[k]
                if cls != "num":  # labels (Q1 Human-like, Imitated Haru)
                    continue
                numbers = re.findall(r"<?-?\.?\d[\d.]*", text)
                if header in {"p", "p (Holm)", "Wilcoxon p"}:
                    assert P_CELL.fullmatch(text), (header, text)
                elif header in {"n", "dof", "Rounds", "Items"}:
                    assert WHOLE.fullmatch(text), (header, text)
                else:
                    assert all(STAT.fullmatch(x) for x in numbers), (header, text)
                checked += len(numbers)
    assert checked > 100
    md = (out / "plain" / "table2.md").read_text(encoding="utf-8")
    table2 = page.table_with("Diff [95% CI]")
    first = next(line for line in md.splitlines() if line.startswith(f"| {table2.rows[0][0][0]} "))
    cells = [cell.strip() for cell in first.strip("|").split("|")]
    assert cells == [text for text, _ in table2.rows[0]]  # Markdown: the same strings
