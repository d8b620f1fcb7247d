"""A benchmark's outputs: one ``runs.csv`` row per run and its ``summary.json``."""

from __future__ import annotations

import csv
import json
from pathlib import Path


def write_outputs(out: Path, rows: list[dict], summary: dict) -> None:
    """``out/runs.csv`` (the rows' keys as its header, each cell ``str`` of its value, quoted where
    it needs it) and ``out/summary.json``."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "runs.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows({k: str(v) for k, v in row.items()} for row in rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")


def read_runs(folder: Path) -> list[dict[str, str]]:
    """The rows of ``folder/runs.csv``, each cell as its text."""
    with open(folder / "runs.csv", newline="") as f:
        return list(csv.DictReader(f))
