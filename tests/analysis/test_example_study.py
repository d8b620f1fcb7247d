"""A study other than the paper's: three conditions and another questionnaire, session to report."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pingouin as pg
import pytest

from analysis.conditions import comparisons, omnibus
from analysis.design import design_from_file

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "protocols" / "examples" / "three_harus.yaml"
HARU = [sys.executable, "-m", "study.cli"]


def _responses(design, n: int = 8, seed: int = 3) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n):
        person = rng.normal(0, 0.5)
        for item in design.items:
            for j, cond in enumerate(design.conditions):
                score = np.clip(np.rint(3 + person + 0.6 * j + rng.normal(0, 0.7)), 1, design.points)
                rows.append((f"SIM{k + 1:02d}", cond, item, float(score)))
    return pd.DataFrame(rows, columns=["participant", "condition", "item", "score"])


def test_three_conditions_get_anova_friedman_and_holm_corrected_pairs():
    design = design_from_file(EXAMPLE)
    assert design.conditions == ("imitated", "self_learned", "scripted") and design.reverse == {"frustrating"}
    data = _responses(design)
    omni = omnibus(data, design).set_index("measure")
    pairs = comparisons(data, design)
    assert list(omni.index) == ["humanlike", "fun", "frustrating", "again", "enjoyment"]
    assert len(pairs) == 5 * 3 and set(zip(pairs["a"], pairs["b"], strict=True)) == {
        ("imitated", "self_learned"),
        ("imitated", "scripted"),
        ("self_learned", "scripted"),
    }
    fun = data[data["item"] == "fun"]
    aov = pg.rm_anova(fun, dv="score", within="condition", subject="participant", correction=True)
    assert omni.loc["fun", "F"] == pytest.approx(float(aov["F"].iloc[0]))
    assert omni.loc["fun", "p_gg"] == pytest.approx(float(aov["p_GG_corr"].iloc[0]))
    fr = pg.friedman(fun, dv="score", within="condition", subject="participant")
    assert omni.loc["fun", "friedman_p"] == pytest.approx(float(fr["p_unc"].iloc[0]))
    # Holm within the measure's three pairs, as R's p.adjust(p, "holm") does it by hand
    mine = pairs[pairs["measure"] == "fun"]
    p = mine["p"].to_numpy()
    order = np.argsort(p)
    expected = np.empty(3)
    expected[order] = np.minimum(1, np.maximum.accumulate(p[order] * (3 - np.arange(3))))
    np.testing.assert_allclose(mine["p_holm"], expected)
    wide = fun.pivot(index="participant", columns="condition", values="score")
    assert mine.iloc[1]["mean_diff"] == pytest.approx((wide["imitated"] - wide["scripted"]).mean())


@pytest.fixture(scope="module")
def simulated(tmp_path_factory) -> Path:
    """The example run as shipped through haru simulate, then haru export (once for the module)."""
    root = tmp_path_factory.mktemp("three")
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy", "MPLBACKEND": "Agg"}
    db = root / "three.db"
    for cmd in (
        ["simulate", "--protocol", str(EXAMPLE), "--participants", "3", "--points", "1"]
        + ["--seed", "2", "--db", str(db), "--no-progress"],
        ["export", "--db", str(db), "--out", str(root / "export"), "--no-parquet"],
    ):
        done = subprocess.run([*HARU, *cmd], capture_output=True, text=True, env=env, cwd=root, timeout=900)
        assert done.returncode == 0, done.stderr
    return root


@pytest.mark.slow  # three simulated sessions of nine rounds with the shipped models (about 40 s of CPU)
def test_the_example_study_runs_from_simulate_to_the_report(simulated):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    outs = {}
    for name, source in (
        ("db", ["--db", str(simulated / "three.db")]),
        ("csv", ["--responses", str(simulated / "export" / "responses.csv")]),
    ):
        out = simulated / name
        done = subprocess.run(
            [*HARU, "analyze", *source, "--out", str(out)],
            capture_output=True,
            text=True,
            env=env,
            timeout=600,
        )
        assert done.returncode == 0, done.stderr
        assert "[SIMULATED DATA]" in done.stdout
        outs[name] = out
    table = pd.read_csv(outs["db"] / "table2.csv")
    assert len(table) == 5 * 3 and set(table["a"]) | set(table["b"]) == {
        "imitated",
        "self_learned",
        "scripted",
    }
    assert table["p_holm"].notna().any() and (table["n"] == 3).all()
    omni = pd.read_csv(outs["db"] / "table2_omnibus.csv")
    assert list(omni["measure"]) == ["humanlike", "fun", "frustrating", "again", "enjoyment"]
    assert {"F", "p_gg", "friedman_Q", "friedman_p"} <= set(omni.columns)
    md = (outs["db"] / "report.md").read_text()
    for label in ("Imitated Haru", "Self-learned Haru", "Scripted Haru", "Frustrating (reversed)"):
        assert label in md
    assert "Reverse-scored item(s) frustrating turned round (6 - answer)" in md
    assert (outs["db"] / "fig7.png").is_file() and (outs["db"] / "fig8.svg").is_file()
    pd.testing.assert_frame_equal(table, pd.read_csv(outs["csv"] / "table2.csv"))  # db and export agree
