"""``haru demo``: a whole simulated user study and its analysis report, on the embedded defaults."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import typer

from study.cli._help import HaruCommand

__all__ = ["register"]


def demo(
    participants: int = typer.Option(18, min=2, max=200, help="Simulated participants (even: both orders)."),
    points: int = typer.Option(2, min=1, max=21, help="Points to win per round (the study uses 21)."),
    seed: int = typer.Option(7, help="Seed of the simulated study."),
    protocol: str = typer.Option("protocols/user_study.yaml", help="The protocol to simulate."),
    out: Path = typer.Option(Path("demo-out"), help="Folder for the demo's database, exports and report."),
) -> None:
    """Simulate the paper's user study (imitated vs self-learned Haru, counterbalanced), then analyse it.

    Every participant is simulated and labelled so; the database, the tidy exports
    and the report (Table II, Fig 7, Fig 8) are written under --out, which is
    replaced on each run.
    """
    from analysis.sources import report_from_db
    from study.definition.protocol import load_protocol, search_roots
    from study.session.registration import load_agents
    from study.session.simulate import simulate_study
    from study.store.db import open_db
    from study.store.export import export

    spec = load_protocol(protocol).model_copy(update={"points": points})
    agents = load_agents(spec, search_roots(protocol), protocol)
    if out.exists():
        if not (out / "demo.db").exists():
            raise ValueError(f"--out {out} exists and is not a haru demo folder; give a new folder")
        shutil.rmtree(out)
    out.mkdir(parents=True)
    db = out / "demo.db"
    start = time.perf_counter()
    print(f"haru demo: {participants} simulated participants, {spec.name}, {points}-point rounds -> {db}")
    conn = open_db(db)
    try:
        ids = simulate_study(conn, spec, agents, participants=participants, seed=seed)
        files = export(conn, out / "export")
    finally:
        conn.close()
    print(
        f"simulated {len(ids)} participants in {time.perf_counter() - start:.0f} s; "
        f"exported {len(files)} files to {out / 'export'}"
    )
    report = report_from_db(db, out / "report")
    print(f"report (SIMULATED DATA): {report.path.resolve().as_uri()}")


def register(app: typer.Typer) -> None:
    """Add ``demo``."""
    app.command(cls=HaruCommand)(demo)
