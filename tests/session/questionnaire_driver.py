"""A child process that asks one questionnaire section at its terminal (the real ``Console``).

    python questionnaire_driver.py [SECTION]
Asks section SECTION (default 0) of questionnaires/haru_experience.yaml for "Haru A"
through ``Console.answer_section``, exactly as a session does, then prints
``stored: item=value ...`` (every commit, in order) and ``submitted``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from study.definition.instrument import load_instrument
from study.session.console import Console
from study.session.contract import SectionRequest
from study.session.manager import SessionAbandoned, SessionPaused

INSTRUMENT = Path(__file__).resolve().parents[2] / "questionnaires" / "haru_experience.yaml"


def main() -> None:
    instrument = load_instrument(INSTRUMENT)
    section = instrument.sections[int(sys.argv[1]) if len(sys.argv) > 1 else 0]
    console = Console()
    stored: list[str] = []
    try:
        console.answer_section(
            SectionRequest(
                instrument,
                section,
                label="Haru A",
                condition="imitated",
                answers={},
                commit=lambda item, value: stored.append(f"{item}={value}"),
            )
        )
    except (SessionPaused, SessionAbandoned) as exc:
        print(f"stopped: {exc}")
    print("stored: " + " ".join(stored))
    print("submitted" if len(stored) >= len(section.items) else "not submitted", flush=True)


if __name__ == "__main__":
    main()
