"""The session as a page sequence: the plan's steps, a new step kind as a page, and the roles' table."""

from __future__ import annotations

from pathlib import Path
from typing import get_args

import pytest
import yaml
from session_helpers import INSTRUMENT, ROOT, write_protocol

from study.definition.protocol import load_protocol, protocol_from_text, search_roots
from study.definition.roles import ROLES, RoleName, roles_where
from study.session.manager import PAGE_SEQUENCE, SessionRunner, plan
from study.session.pages import Context, Page, PageSequence, Step, stem
from study.session.registration import load_agents, register
from study.session.simulate import SimulatedParticipant
from study.store import session_rows
from study.store.db import open_db

# The steps of protocols/teach.yaml with the questionnaire of haru_experience.yaml, as the
# session manager before the page classes (if/elif on the step kind, commit 766673c) planned them.
TEACH_WITH_QUESTIONNAIRE = [
    "briefing",
    "1:demonstration:intro",
    "2:watching:intro",
    *[k for r in range(1, 5) for k in (f"1:demonstration:round:{r}", f"2:watching:round:{r}")],
    *[f"1:demonstration:questionnaire:{s}" for s in ("overall", "performance", "experience")],
    *[f"2:watching:questionnaire:{s}" for s in ("overall", "performance", "experience")],
    "3:final_test:intro",
    "3:final_test:round:1",
    "3:final_test:round:2",
    *[f"3:final_test:questionnaire:{s}" for s in ("overall", "performance", "experience")],
    "debriefing",
]


def _teach_with_questionnaire():
    data = yaml.safe_load((ROOT / "protocols" / "teach.yaml").read_text())
    data["instrument"] = str(INSTRUMENT)
    roots = search_roots(ROOT / "protocols" / "teach.yaml")
    return protocol_from_text(yaml.safe_dump(data), "teach+questionnaire", roots)


def test_the_plan_takes_turns_where_the_role_says_and_each_step_knows_its_page():
    protocol = _teach_with_questionnaire()
    steps = plan(protocol, protocol.condition_ids)
    assert [s.key for s in steps] == TEACH_WITH_QUESTIONNAIRE
    assert all(s.kind == s.page.kind for s in steps)
    assert steps[4].describe(protocol) == "round 1 of 4 with Haru (learning)"
    assert steps[11].describe(protocol) == "questionnaire part 'overall' for Haru (partner)"
    assert steps[2].describe(protocol) == "introduction of Haru (learning)"
    assert steps[-1].describe(protocol) == "debriefing"


class Pause(Page):
    """A step kind added by a study: a pause screen after each condition's questionnaire."""

    kind = "pause"

    def steps(self, protocol, position=-1, condition=""):
        return [self.step(f"{stem(position, condition)}:pause", position, condition)]

    def describe(self, step: Step, protocol) -> str:
        return f"pause after {protocol.label(step.position)}"

    def run(self, context: Context, step: Step) -> None:
        context.frontend.show("Pause", f"Take a break after {context.protocol.label(step.position)}.")


class Reads(SimulatedParticipant):
    def __init__(self, protocol, seed: int) -> None:
        super().__init__(protocol, seed)
        self.screens: list[tuple[str, str]] = []

    def show(self, title: str, text: str) -> None:
        self.screens.append((title, text))


def test_a_new_step_kind_is_a_page_in_the_sequence(tmp_path: Path):
    protocol = load_protocol(write_protocol(tmp_path))
    pages = PageSequence(
        start=PAGE_SEQUENCE.start,
        per_condition=(*PAGE_SEQUENCE.per_condition, Pause()),
        end=PAGE_SEQUENCE.end,
    )
    agents = load_agents(protocol)
    conn = open_db(tmp_path / "study.db")
    person = Reads(protocol, 3)
    session = register(conn, protocol, person, "SIM01", seed=3, agents=agents)
    SessionRunner(conn, session, protocol, person, agents, pages=pages).run()
    done = session_rows.session_steps(conn, session.id)
    first, second = session.order
    assert [k for k in done if k.endswith(":pause")] == [f"1:{first}:pause", f"2:{second}:pause"]
    assert done.index(f"1:{first}:pause") == done.index(f"2:{second}:intro") - 1  # after the questionnaire
    assert ("Pause", "Take a break after Haru A.") in person.screens
    assert list(session_rows.sessions(conn)["status"]) == ["complete"]
    conn.close()


def test_the_roles_table_names_every_role_and_the_checks_name_the_roles_it_flags():
    assert tuple(ROLES) == get_args(RoleName)
    assert roles_where("taught") == "watch or test"
    assert roles_where("demonstrates") == "teach"
    assert [name for name, role in ROLES.items() if role.learning] == ["teach", "watch"]
    assert [name for name, role in ROLES.items() if not role.live] == ["play"]


@pytest.mark.parametrize("role", ["play", "teach", "test"])
def test_seconds_and_opponent_go_only_with_a_role_that_flags_them(tmp_path: Path, role: str):
    data = yaml.safe_load((ROOT / "protocols" / "teach.yaml").read_text())
    watch = data["conditions"][1]
    data["conditions"][2].update(seconds=20)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(ValueError, match="'seconds' goes with role watch"):
        load_protocol(path)
    data["conditions"][2].pop("seconds")
    data["conditions"][2].update(
        opponent=watch["opponent"], role=role, agent="taught" if role == "test" else "s1"
    )
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(ValueError, match="'opponent' goes with role watch, and watch needs one"):
        load_protocol(path)
