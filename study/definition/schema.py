"""Shared YAML-loading helpers for protocols and instruments: one-line errors naming file and field."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

__all__ = ["SpecError", "Strict", "read_yaml", "validate"]


class SpecError(ValueError):
    """A protocol or instrument file that is wrong: the message names the file, the field and the fix."""


class Strict(BaseModel):
    """A frozen model that refuses unknown fields (a typo is an error, never silently ignored)."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def read_yaml(path: str | Path, what: str) -> tuple[dict[str, Any], str]:
    """The mapping in a YAML file and its text; ``SpecError`` if missing, unreadable or not a mapping."""
    file = Path(path)
    if not file.is_file():
        hint = f" (looked in {file.resolve().parent})" if not file.is_absolute() else ""
        raise SpecError(f"{what} file {file} not found{hint}; give the path of a .yaml {what} file")
    try:
        text = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"{file}: cannot read the {what} file ({exc})") from exc
    return parse_yaml(text, str(file), what), text


def parse_yaml(text: str, source: str, what: str) -> dict[str, Any]:
    """The mapping in YAML ``text``; ``SpecError`` naming ``source`` and the line if it is broken."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise SpecError(f"{source}: broken YAML{where}: {problem}; fix the {what} file's syntax") from exc
    if not isinstance(data, dict):
        raise SpecError(
            f"{source}: a {what} file must be a YAML mapping (key: value lines), got {type(data).__name__}"
        )
    return data


def _field(loc: tuple) -> str:
    parts: list[str] = []
    for part in loc:
        if isinstance(part, int):
            parts.append(f"[{part}]")
        else:
            parts.append(("." if parts else "") + str(part))
    return "".join(parts)


def validate(model: type[BaseModel], data: dict[str, Any], source: str, context: dict | None = None) -> Any:
    """``model`` built from ``data``; the first problem as one ``SpecError`` line naming the field."""
    try:
        return model.model_validate(data, context=context)
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        field = _field(tuple(p for p in err["loc"] if not str(p).startswith("function-")))
        kind = err["type"]
        if kind == "extra_forbidden":
            allowed = ", ".join(_allowed(model, err["loc"][:-1]))
            message = f"unknown field (allowed here: {allowed})" if allowed else "unknown field"
        elif kind == "missing":
            message = "required field is missing"
        else:
            message = err["msg"].removeprefix("Value error, ")
            if "input" in err and kind not in ("value_error", "assertion_error"):
                message += f" (got {err['input']!r:.60})"
        more = len(exc.errors()) - 1
        tail = f" [and {more} more problem{'s' if more > 1 else ''}]" if more else ""
        where = f"field '{field}': " if field else ""
        raise SpecError(f"{source}: {where}{message}{tail}") from None


def _allowed(model: type[BaseModel], loc: tuple) -> list[str]:
    """The field names a model accepts at ``loc`` (best effort, for the 'unknown field' hint)."""
    current: Any = model
    for part in loc:
        if isinstance(part, int):
            continue
        info = getattr(current, "model_fields", {}).get(part)
        if info is None:
            return []
        current = _inner(info.annotation)
    return sorted(getattr(current, "model_fields", {}))


def _inner(annotation: Any) -> Any:
    for arg in getattr(annotation, "__args__", ()) or ():
        found = _inner(arg)
        if hasattr(found, "model_fields"):
            return found
    return annotation
