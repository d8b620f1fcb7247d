"""``haru play``: --save checked before playing, no display refused in one line, the start prompt on."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

import study.game.window as window_module
from study.cli import app
from study.game.match import MatchConfig, _Columns, play_match
from study.game.players import make_player
from study.game.window import NO_DISPLAY

ROOT = Path(__file__).resolve().parents[2]


def haru_play(args: list[str], cwd: Path, **env: str | None) -> subprocess.CompletedProcess:
    environ = {**os.environ, "PYTHONPATH": str(ROOT), "SDL_AUDIODRIVER": "dummy"}
    for name, value in env.items():
        if value is None:
            environ.pop(name, None)
        else:
            environ[name] = value
    return subprocess.run(
        [sys.executable, "-m", "study.cli", "play", *args],
        capture_output=True,
        text=True,
        cwd=str(cwd),
        env=environ,
        timeout=180,
    )


@pytest.mark.parametrize(
    ("save", "message"),
    [
        ("nodir/me.npz", "--save nodir/me.npz: the folder nodir does not exist; create it or save elsewhere"),
        ("me.txt", "--save me.txt: give a file name ending in .npz, e.g. me.npz"),
        ("afile/me.npz", "--save afile/me.npz: afile is not a folder; save elsewhere"),
        ("adir.npz", "--save adir.npz is a folder; give a file name ending in .npz"),
    ],
)
def test_a_save_path_that_cannot_be_written_is_refused_before_playing(tmp_path, save, message):
    (tmp_path / "afile").write_text("not a folder")
    (tmp_path / "adir.npz").mkdir()
    args = ["--headless", "--left", "s1", "--right", "s2", "--points", "21", "--seed", "1", "--save", save]
    out = haru_play(args, tmp_path)
    assert out.returncode == 2, out.stdout + out.stderr
    assert out.stderr == f"haru: error: {message}\n"
    assert out.stdout == ""  # nothing was played
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir.npz", "afile"]


def test_a_good_save_path_still_saves(tmp_path):
    args = ["--headless", "--left", "s1", "--right", "s2", "--points", "1", "--seed", "1", "--save", "me.npz"]
    out = haru_play(args, tmp_path)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "me.npz").is_file() and "saved" in out.stdout


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the DISPLAY rule is Linux's")
def test_no_display_is_one_line_instead_of_a_traceback_or_an_invisible_window(tmp_path):
    out = haru_play(
        ["--left", "s1", "--right", "s2", "--points", "1", "--no-voice"],
        tmp_path,
        SDL_VIDEODRIVER=None,
        DISPLAY=None,
        WAYLAND_DISPLAY=None,
    )
    assert out.returncode == 2, out.stdout + out.stderr
    assert out.stderr == f"haru: error: {NO_DISPLAY}\n" and out.stdout == ""


def test_help_documents_the_display_rule_and_the_start_prompt():
    result = CliRunner().invoke(app, ["play", "--help"], terminal_width=200)
    text = " ".join(result.output.split())
    assert "SDL_VIDEODRIVER" in text and "DISPLAY or WAYLAND_DISPLAY" in text and "--headless" in text
    assert "waits for Space" in text


@pytest.fixture
def played(monkeypatch):
    """``play_in_window`` replaced: its keyword arguments are kept, a short headless round returned."""
    calls: list[dict] = []
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # the tests' display, named on purpose
    result = {"frames": 30}

    def fake(haru, right="human", **kwargs):
        calls.append(kwargs)
        if not result["frames"]:  # Esc at the start prompt: an interrupted round of no frames
            return _Columns(1).trajectory(status="interrupted")
        cfg = MatchConfig(points=1, seed=1, max_frames=result["frames"])
        return play_match(haru, make_player("s2", seed=2), config=cfg)

    monkeypatch.setattr(window_module, "play_in_window", fake)
    return calls, result


def test_haru_play_turns_the_start_prompt_on(played, tmp_path):
    calls, _ = played
    save = tmp_path / "me.npz"
    result = CliRunner().invoke(
        app, ["play", "--left", "s1", "--right", "s2", "--points", "1", "--no-voice", "--save", str(save)]
    )
    assert result.exit_code == 0, result.output
    assert calls and calls[0]["start_prompt"] is True
    assert save.is_file()


def test_a_round_cancelled_at_the_start_prompt_saves_nothing(played, tmp_path):
    _, result_spec = played
    result_spec["frames"] = 0
    save = tmp_path / "me.npz"
    args = ["play", "--left", "s1", "--right", "s2", "--no-voice", "--save", str(save)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "cancelled before it started" in result.output and not save.exists()
