"""analysis.writers: display tables through pandas' Markdown and LaTeX writers."""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.writers import latex_table, markdown_table, tex_escape

SHOWN = pd.DataFrame(
    {
        "Measure": ["A & B_c #1 50% {x}", "order a>b | 9"],
        "ε (GG)": ["0.81", np.nan],
        "mean±sd": ["1.00±0.20", None],
        "p": ["<.001", ".050"],
    }
)


def _cells(line: str) -> list[str]:
    """A Markdown table row's cells, unescaped pipes kept inside their cell."""
    inner = line.strip()[1:-1].replace(r"\|", "\0")
    return [c.strip().replace("\0", r"\|") for c in inner.split("|")]


def test_markdown_is_a_pipe_table_of_the_cells_as_they_are():
    lines = markdown_table(SHOWN).splitlines()
    assert len(lines) == 2 + len(SHOWN)
    assert _cells(lines[0]) == ["Measure", "ε (GG)", "mean±sd", "p"]
    assert all(set(c) == {"-"} for c in _cells(lines[1]))
    # No number parsing (.050 stays .050), missing is n/a, a pipe inside a cell is escaped.
    assert _cells(lines[2]) == ["A & B_c #1 50% {x}", "0.81", "1.00±0.20", "<.001"]
    assert _cells(lines[3]) == [r"order a>b \| 9", "n/a", "n/a", ".050"]
    assert len({len(line) for line in lines}) == 1  # columns padded to one width


def test_markdown_escapes_emphasis_marks():
    key = pd.DataFrame({"Abbreviation": ["*, **, ***"], "Meaning": ["* p < .05"]})
    assert _cells(markdown_table(key).splitlines()[2]) == [r"\*, \*\*, \*\*\*", r"\* p < .05"]


def test_tex_escape_escapes_every_special_character_and_puts_symbols_in_math():
    assert tex_escape(r"& % $ # _ { } ~ ^ \ ") == (
        r"\& \% \$ \# \_ \{ \} \textasciitilde{} \textasciicircum{} \textbackslash{} "
    )
    symbols = r"$<$.001 1.00$\pm$0.20 $\varepsilon$ $\alpha$ SD$^2$ $>$"
    assert tex_escape("<.001 1.00±0.20 ε α SD² >") == symbols


def test_latex_is_a_booktabs_float_with_caption_label_and_escaped_cells():
    tex = latex_table(SHOWN, caption="Caption: 95% CI & d_z", label="tab:x")
    lines = tex.splitlines()
    assert lines[:8] == [
        r"\begin{table}[t]",
        r"\centering",
        r"\caption{Caption: 95\% CI \& d\_z}",
        r"\label{tab:x}",
        r"\begin{tabular}{lrrr}",
        r"\toprule",
        r"Measure & $\varepsilon$ (GG) & mean$\pm$sd & p \\",
        r"\midrule",
    ]
    assert lines[8] == r"A \& B\_c \#1 50\% \{x\} & 0.81 & 1.00$\pm$0.20 & $<$.001 \\"
    assert lines[9] == r"order a$>$b | 9 & n/a & n/a & .050 \\"
    assert lines[10:] == [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    # Every row has one cell per column; braces and math shifts balance once escapes are set aside.
    assert all(line.replace(r"\&", "").count("&") == 3 for line in (lines[6], lines[8], lines[9]))
    bare = tex.replace(r"\{", "").replace(r"\}", "").replace(r"\$", "")
    assert bare.count("{") == bare.count("}") and bare.count("$") % 2 == 0
