"""The roles a condition plays in a session, as one table: ``ROLES``.

A condition's ``role`` (``play``, ``teach``, ``watch`` or ``test``) names a row of the
table, and the row is all the role means. The protocol's checks
(``study.definition.protocol``), the session's plan and its rounds (``study.session``) and
the live teaching read the row's flags; none of them compares a role's name. A new role is
a new row (and its name in ``RoleName``); the checks and the session follow its flags.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

__all__ = ["RoleName", "Role", "ROLES", "roles_where"]

RoleName = Literal["play", "teach", "watch", "test"]


@dataclass(frozen=True, slots=True)
class Role:
    """What a condition's role means for its rounds (one row of ``ROLES``)."""

    name: RoleName
    description: str
    # Haru is the session's taught version: the condition's agent is ``taught``.
    taught: bool = False
    # Needs the protocol's ``teaching`` block; in a teaching session the learner gives the
    # round's Haru and options.
    live: bool = False
    # The person's rounds are the learner's demonstrations; the first one starts the learner.
    demonstrates: bool = False
    # The person labels Haru with P/N (the protocol needs ``feedback: true``); the learner learns
    # from the labels.
    labels: bool = False
    # Haru plays the condition's ``opponent`` (a scripted player) while the person watches.
    opponent: bool = False
    # ``seconds`` may set how long Haru plays a round (it ends capped, not at the points).
    timed: bool = False
    # The rounds take turns with those of the demonstrating condition right before it, which
    # has as many (its introduction comes after that condition's).
    takes_turns: bool = False
    # Haru is the learner's last version, learning stopped: the introduction ends the teaching,
    # and the condition comes after the demonstrating ones.
    frozen: bool = False
    # The protocol's text that introduces the condition.
    briefing: Literal["condition_briefing", "watch_briefing"] = "condition_briefing"

    @property
    def learning(self) -> bool:
        """Whether the learner runs during the rounds (a live role not frozen)."""
        return self.live and not self.frozen


ROLES: dict[str, Role] = {
    role.name: role
    for role in (
        Role("play", "against a fixed agent"),
        Role(
            "teach",
            "the person's rounds teach Haru live (their demonstrations)",
            live=True,
            demonstrates=True,
        ),
        Role(
            "watch",
            "the person watches the newest taught Haru play 'opponent' and labels it with P/N (its "
            "rounds go between the teach rounds)",
            taught=True,
            live=True,
            labels=True,
            opponent=True,
            timed=True,
            takes_turns=True,
            briefing="watch_briefing",
        ),
        Role("test", "against the taught Haru, learning stopped", taught=True, live=True, frozen=True),
    )
}
assert tuple(ROLES) == get_args(RoleName)  # one name per row


def roles_where(flag: str) -> str:
    """The names of the roles with ``flag`` set, for a message: 'watch' or 'watch or test'."""
    return " or ".join(name for name, role in ROLES.items() if getattr(role, flag))
