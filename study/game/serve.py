"""When a learned player serves: a decision of its own, apart from the policy network.

After a point the winner serves: the game ignores FIRE for about ``SERVE_OPENS_FRAMES``
frames, then takes the first FIRE; a server that has not served ``SERVE_LIMIT_FRAMES``
frames after the point gets a -1 reward with no point (the serve timer), and the
game waits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SERVE_LIMIT_FRAMES", "SERVE_OPENS_FRAMES", "ServeTiming", "Serving"]

SERVE_LIMIT_FRAMES = 120
SERVE_OPENS_FRAMES = 62  # after a point the game ignores FIRE for about this many frames


@dataclass(frozen=True, slots=True)
class ServeTiming:
    """When a learned player serves: its own decision, apart from the policy network.

    A serve is one FIRE frame in some 60 frames of an empty field, with nothing in the
    state to time it by, so a policy cloned from it (deterministic or sampled) serves
    rarely or never. Instead each serve waits a delay (frames since the ball left play)
    drawn from ``delays``: for an imitated Haru the demonstrator's own serve delays
    (``source="demonstrations"``, see ``study.learning.data.serve_timing``); for a
    self-learned one a fixed human-like range (``source="rule"``). If that press is
    ignored (too early, or the opponent's serve), FIRE is pressed again every
    ``retry_frames``, and a serve made so has source ``retry``: ``Trajectory.serves``
    records the source of every serve.
    """

    delays: tuple[int, ...] = tuple(range(64, 91, 2))
    source: str = "rule"
    retry_frames: int = 10

    def __post_init__(self) -> None:
        if not self.delays or not all(0 <= d < SERVE_LIMIT_FRAMES for d in self.delays):
            raise ValueError(f"serve delays {self.delays} must be frames in 0..{SERVE_LIMIT_FRAMES - 1}")
        if self.retry_frames < 1:
            raise ValueError(f"retry_frames={self.retry_frames} must be at least 1")

    def to_json(self) -> dict:
        return {"delays": list(self.delays), "source": self.source, "retry_frames": self.retry_frames}

    @classmethod
    def from_json(cls, data: dict | None) -> ServeTiming:
        """From a sidecar's ``serve`` entry; a model without one serves by the rule."""
        if not data:
            return cls()
        delays = tuple(int(d) for d in data["delays"])
        return cls(delays, str(data["source"]), int(data.get("retry_frames", 10)))


class Serving:
    """One player's serve clock: ``fire(in_play)`` once per frame says whether to press FIRE now."""

    def __init__(self, timing: ServeTiming, seed: int | None = None) -> None:
        self.timing, self.seed = timing, seed
        self.reset()

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self.waited, self.delay = 0, self._draw()
        self.serve_source: str | None = None

    def _draw(self) -> int:
        return int(self.timing.delays[int(self.rng.integers(len(self.timing.delays)))])

    def fire(self, in_play: bool) -> bool:
        if in_play:
            if self.waited:
                self.waited, self.delay = 0, self._draw()
            return False
        self.waited += 1
        late = self.waited - self.delay
        if late == 0:
            self.serve_source = self.timing.source
            return True
        if late > 0 and late % self.timing.retry_frames == 0:
            self.serve_source = "retry"
            return True
        return False
