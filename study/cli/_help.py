"""The command classes of ``haru``: Typer's, with flags shown as flags in ``--help``.

Typer's rich help prints a type beside every option, ``<bool>`` for a flag such as
``--holm`` or ``--help`` too, although a flag takes no value. A flag here gets an empty
metavar, so its help row shows the flag and its text only. Every ``typer.Typer`` of the
CLI is made with ``cls=HaruGroup`` and every command with ``cls=HaruCommand``
(``tests/test_cli_help.py`` walks them all).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from typer.core import TyperCommand, TyperGroup

__all__ = ["HaruCommand", "HaruGroup"]


def _flags_untyped(params: Iterable[Any]) -> None:
    for param in params:
        if getattr(param, "is_flag", False) and param.metavar is None:
            param.metavar = ""  # a flag takes no value: no type to show


class _UntypedFlags:
    """Flags (the command's own and ``--help``) with no type in ``--help``."""

    params: list[Any]

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        _flags_untyped(self.params)

    def get_help_option(self, ctx: Any) -> Any:
        option = super().get_help_option(ctx)  # made on first use
        _flags_untyped([option] if option is not None else [])
        return option


class HaruCommand(_UntypedFlags, TyperCommand):
    """A ``haru`` command."""


class HaruGroup(_UntypedFlags, TyperGroup):
    """A ``haru`` group of commands (``haru`` itself, ``haru session``, ...)."""
