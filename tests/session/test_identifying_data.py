"""No identifying data gets in: participant ids are short codes, demographics never ask for names.

The id rule is the protocol's ``participant_id_pattern`` (1 to 4 capital letters then 1 to
4 digits by default); simulated ids follow the store's ``is_simulated_id``, in registration
as in the store. Demographics that are free text or ask for a name or contact are refused
when the protocol is loaded, long before anyone gives consent.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from session_helpers import HARU, ROOT, write_protocol

from study.definition.protocol import load_protocol, protocol_from_text
from study.definition.schema import SpecError
from study.session.registration import register
from study.session.simulate import SimulatedParticipant, next_sim_ids
from study.store import session_rows
from study.store.db import StoreError, open_db
from study.store.session_rows import add_participant

ANSWERS = {"age": 30, "gender": "female", "background": "humanities or other", "gaming": "never"}


class Desk:
    """A real participant's frontend that only registers (consent given, fixed demographics)."""

    simulated = False

    def __init__(self) -> None:
        self.asked: list[str] = []

    def consent(self, text: str) -> bool:
        self.asked.append("consent")
        return True

    def demographics(self, fields):
        self.asked.append("demographics")
        return {f.id: ANSWERS[f.id] for f in fields}


def with_pattern(folder: Path, pattern: str) -> Path:
    """The test protocol with another participant_id_pattern than the one shipped."""
    path = write_protocol(folder)
    shipped = 'participant_id_pattern: "[A-Z]{1,4}[0-9]{1,4}"'
    assert shipped in path.read_text()
    path.write_text(path.read_text().replace(shipped, f"participant_id_pattern: {pattern}"))
    return path


@pytest.mark.parametrize(
    "participant", ["JohnSmith", "John_Smith", "Smith-John", "John Smith", "p07", "P12345"]
)
def test_ids_that_are_not_short_codes_are_refused_before_consent(tmp_path: Path, participant: str):
    protocol = load_protocol(write_protocol(tmp_path))
    conn = open_db(tmp_path / "study.db")
    desk = Desk()
    with pytest.raises(
        ValueError, match="is not a pseudonymous code; use 1 to 4 capital letters then 1 to 4 digits"
    ):
        register(conn, protocol, desk, participant, seed=1)
    assert desk.asked == [] and session_rows.participants(conn).empty


def test_a_short_code_registers(tmp_path: Path):
    protocol = load_protocol(write_protocol(tmp_path))
    conn = open_db(tmp_path / "study.db")
    session = register(conn, protocol, Desk(), "P07", seed=1)
    assert session.participant == "P07" and not session.simulated
    assert list(session_rows.participants(conn)["participant"]) == ["P07"]


def test_the_protocol_sets_the_id_pattern(tmp_path: Path):
    protocol = load_protocol(with_pattern(tmp_path, "'HRI[0-9]{3}'"))
    conn = open_db(tmp_path / "study.db")
    assert register(conn, protocol, Desk(), "HRI001", seed=1).participant == "HRI001"
    with pytest.raises(ValueError, match=r"participant_id_pattern HRI\[0-9\]\{3\}"):
        register(conn, protocol, Desk(), "P07", seed=1)


@pytest.mark.parametrize(
    ("pattern", "message"),
    [
        ("'[A-Z'", "is not a regular expression"),
        ("'[A-Za-z]+[0-9]*'", "accepts 'Jane', which looks like a name or contact"),
        ("'[A-Za-z_]{1,12}'", "accepts 'Jane'"),
        ("'[0-9+]{1,16}'", "accepts '01711234567'"),
    ],
)
def test_an_id_pattern_that_lets_names_in_is_refused_on_load(tmp_path: Path, pattern: str, message: str):
    path = with_pattern(tmp_path, pattern)
    with pytest.raises(SpecError) as info:
        load_protocol(path)
    assert str(info.value).startswith(f"{path}: field 'participant_id_pattern': ") and message in str(
        info.value
    )


@pytest.mark.parametrize("participant", ["SIM07", "sim07", "Sim7", "SIMA01", "P07", "S07"])
@pytest.mark.parametrize("simulated", [True, False])
def test_registration_and_the_store_apply_one_simulated_id_rule(
    tmp_path: Path, participant: str, simulated: bool
):
    from study.definition.ids import check_participant_id

    protocol = load_protocol(write_protocol(tmp_path), agents=False)
    conn = open_db(tmp_path / "study.db")
    try:
        check_participant_id(participant, simulated=simulated, pattern=protocol.participant_id_pattern)
    except ValueError:
        return  # refused before the store is asked
    add_participant(conn, participant=participant, demographics={}, consent_time=None, simulated=simulated)


def test_a_simulated_id_accepted_by_registration_is_accepted_by_the_store(tmp_path: Path):
    protocol = load_protocol(write_protocol(tmp_path))
    conn = open_db(tmp_path / "study.db")
    session = register(conn, protocol, SimulatedParticipant(protocol, seed=1), "sim07", seed=1)
    assert session.simulated and bool(session_rows.participants(conn)["simulated"].iloc[0])
    assert next_sim_ids(conn, 2) == ["SIM08", "SIM09"]  # sim07 is a simulated id to the numbering too
    with pytest.raises(ValueError, match="must not start with SIM"):
        register(conn, protocol, Desk(), "SIM08", seed=1)
    with pytest.raises(StoreError, match="start with SIM"):
        add_participant(conn, participant="Sim9", demographics={}, consent_time=None, simulated=False)


NEW = "  - id: gaming\n"


@pytest.mark.parametrize(
    ("demographic", "message"),
    [
        ("id: name\n    prompt: Your name", "demographic 'name' asks for a name or contact detail ('name')"),
        ("id: first_name\n    prompt: First name", "demographic 'first_name' asks for a name"),
        ("id: e_mail\n    prompt: Where can we send the results?", "('e mail')"),
        (
            "id: reply\n    prompt: Your e-mail for the results",
            "demographic 'reply' asks for a name or contact",
        ),
        ("id: phone_number\n    prompt: Phone", "('phone')"),
        ("id: home\n    prompt: Home address\n    kind: choice\n    choices: [a, b]", "('address')"),
        ("id: contact\n    prompt: How may we reach you?", "('contact')"),
        ("id: later\n    prompt: How can we contact you?\n    kind: int", "('contact you')"),
        ("id: hobby\n    prompt: Your favourite hobby", "demographic 'hobby' takes free text (kind: text"),
        ("id: hobby\n    prompt: Your favourite hobby\n    kind: text", "make it kind: int"),
    ],
)
def test_demographics_asking_names_contacts_or_free_text_are_refused_on_load(
    tmp_path: Path, demographic: str, message: str
):
    path = write_protocol(tmp_path)
    path.write_text(path.read_text().replace(NEW, f"  - {demographic}\n{NEW}", 1))
    with pytest.raises(SpecError) as info:
        load_protocol(path)
    text = str(info.value)
    assert "\n" not in text and text.startswith(f"{path}: field 'demographics[3]': ") and message in text
    assert "remove it from the protocol's demographics" in text or "kind: choice" in text


def test_a_fair_question_about_robots_loads(tmp_path: Path):
    path = write_protocol(tmp_path)
    fair = (
        "  - id: robots\n    prompt: Prior contact with robots\n    kind: choice\n    choices: [none, some]\n"
    )
    path.write_text(path.read_text().replace(NEW, fair + NEW, 1))
    assert load_protocol(path).demographics[3].id == "robots"


def test_a_stored_protocol_is_not_refused_for_demographics_it_already_asked(tmp_path: Path):
    path = write_protocol(tmp_path)
    text = path.read_text().replace(NEW, "  - id: hobby\n    prompt: Your hobby\n" + NEW, 1)
    assert protocol_from_text(text, "stored protocol", stored=True).demographics[3].kind == "text"
    with pytest.raises(SpecError, match="takes free text"):
        protocol_from_text(text, "new protocol")


def test_haru_session_run_refuses_a_name_before_consent(tmp_path: Path, protocol_file: Path, env: dict):
    done = subprocess.run(
        [
            HARU,
            "session",
            "run",
            "--protocol",
            str(protocol_file),
            "--participant",
            "JohnSmith",
            "--db",
            str(tmp_path / "x.db"),
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
        timeout=120,
    )
    assert done.returncode == 2, done.stdout + done.stderr
    assert "haru: error: participant id 'JohnSmith' is not a pseudonymous code" in done.stderr
    assert "Consent" not in done.stdout
