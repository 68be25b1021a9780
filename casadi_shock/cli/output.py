"""What a command prints: its text, or one JSON document that carries the units of its numbers,
the versions that made it, the inputs it solved and any warnings; and the document of an error."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import dataclass


@dataclass
class Reply:
    """A command's answer: ``text`` to print, ``document`` to print as JSON under ``--json``
    (:func:`document` adds versions and warnings), what to do after printing (``then``), an error
    to raise once printed, and the ``inputs`` it solved. Text, document and inputs may each be a
    function that makes them, called only where they are printed."""

    text: str | Callable[[], str]
    document: dict | Callable[[], dict]
    then: Callable[[], None] | None = None
    error: Exception | None = None
    inputs: object = None


def versions() -> dict[str, str]:
    """The versions of this package, CasADi, NumPy, SciPy and Python."""
    import platform
    from importlib import metadata  # here: a command that prints no JSON has no use for it

    out = {}
    for name in ("casadi-shock", "casadi", "numpy", "scipy"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "unknown"
    out["python"] = platform.python_version()
    return out


def document(command: str, body: dict, inputs: object, warnings: list[str]) -> dict:
    """A command's JSON document: its results (with their ``units``), then ``warnings``, the
    ``inputs`` it solved, the command and the ``versions``."""
    inputs = inputs() if callable(inputs) else inputs
    body = body() if callable(body) else body
    return {**body, "warnings": warnings, "inputs": inputs, "command": command, "versions": versions()}


def error_document(command: str | None, kind: str, message: str, status: int) -> dict:
    """The JSON document of a command that failed."""
    return {
        "error": {"kind": kind, "message": message, "exit_status": status},
        "command": command,
        "versions": versions(),
    }


def dumps(value: dict) -> str:
    """JSON with NaN and infinities as null (strict JSON has neither)."""
    return json.dumps(_strict(value), indent=2, allow_nan=False)


def _strict(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _strict(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(item) for item in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _strict(dataclasses.asdict(value))
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):  # a numpy scalar
        return _strict(value.item())
    return value
