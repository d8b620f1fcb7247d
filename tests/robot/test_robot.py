"""Haru's expressive behaviour on game events, with the lines read from a file."""

import io

import pytest

from study.game.match import MatchConfig, play_match
from study.game.players import make_player
from study.robot.backends import ConsoleBackend, FaceState, SpeechBackend
from study.robot.robot import Emotion, Robot, load_lines
from study.robot.sdk import load_backend


def test_robot_reacts_to_every_point_and_the_end_of_the_match():
    face, out = FaceState(), io.StringIO()
    robot = Robot((face, ConsoleBackend(out)), seed=0)
    t = play_match(
        make_player("s1", seed=1),
        make_player("s2", seed=2),
        config=MatchConfig(points=3, seed=1),
        listeners=(robot,),
    )
    events = [e for e, _, _ in robot.events]
    haru_points, human_points = t.final_score
    assert events.count("haru_scores") == haru_points and events.count("haru_concedes") == human_points
    assert events[-1] == ("haru_wins" if haru_points > human_points else "haru_loses")
    assert face.emotion is (Emotion.EXCITED if haru_points > human_points else Emotion.DISAPPOINTED)
    lines = load_lines()
    assert all(text in lines[event] for event, _, text in robot.events)
    assert out.getvalue().count('Haru: "') == len(robot.events)


def test_lines_come_from_an_editable_file(tmp_path):
    path = tmp_path / "lines.yaml"
    path.write_text(
        "haru_scores: [Mine!]\nharu_concedes: [Yours.]\nharu_wins: [W]\nharu_loses: [L]\nround_start: [Go]\n"
    )
    robot = Robot((FaceState(),), lines=load_lines(path))
    robot.on_point("left", 1, 0)
    assert robot.events[-1] == ("haru_scores", Emotion.HAPPY, "Mine!")
    robot.on_point("right", 1, 1)
    assert robot.events[-1][1] is Emotion.SAD


@pytest.mark.parametrize(
    "text, message",
    [
        ("haru_scores: [a]\n", "'haru_concedes' needs a list"),
        ("haru_scores: [a\n", "not valid YAML"),
    ],
)
def test_a_broken_lines_file_says_which_and_why(tmp_path, text, message):
    path = tmp_path / "lines.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        load_lines(path)


def test_speech_without_espeak_is_silent_with_one_notice(monkeypatch):
    monkeypatch.setattr("shutil.which", lambda name: None)
    notice = io.StringIO()
    speech = SpeechBackend(notice=notice)
    speech.say("hello")
    speech.say("again")
    assert not speech.available and notice.getvalue().count("espeak-ng is not installed") == 1


def test_robot_sdk_backend_is_loaded_by_name_and_checked():
    backend = load_backend("study.robot.backends:FaceState")
    backend.express(Emotion.HAPPY)
    assert backend.emotion is Emotion.HAPPY
    with pytest.raises(ValueError, match="must look like"):
        load_backend("nocolon")
    with pytest.raises(ValueError, match="cannot import"):
        load_backend("no_such_module_xyz:Thing")
