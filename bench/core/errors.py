"""The one error hierarchy of svrbench; the runner maps each class to a record status by type.

- :class:`InputError`: bad user input (a file, key or option, and what is wrong with it); the CLI
  exits 2 with one stderr line, the runner marks the item ``failed``.
- :class:`StageFailed`: a stage of a method or of the evaluation could not produce its result:
  :class:`MethodFailed` (status ``failed``), :class:`MethodTimeout` (status ``timeout``),
  :class:`EstimationFailed` (an estimate such as an elevation search did not converge).
- :class:`WeightsUnavailable`: a checkpoint a learned part needs is absent; its value is ``null``
  with the reason ``weights-unavailable`` (never a silent substitute).
- :class:`RequirementsMissing`: a method preset's repository / environment / checkpoints are absent
  (status ``skipped``, the message says what is missing and how to get it).
"""

from __future__ import annotations

from pathlib import Path


class SvrbenchError(Exception):
    """Root of every error svrbench raises on purpose."""


def one_line(text: object) -> str:
    """``text`` as one printable line: whitespace runs (newlines included) become one space, other control
    characters (the ESC of a terminal sequence, NUL) are written as ``\\xNN``."""
    flat = " ".join(str(text).split())
    return flat if flat.isprintable() else "".join(c if c.isprintable() else f"\\x{ord(c):02x}" for c in flat)



class InputError(SvrbenchError, ValueError):
    """Bad user input. ``str(err)`` is ``"<where>: <problem>"``, fit for one stderr line."""

    def __init__(self, where: object, problem: str):
        self.where = one_line(where)
        self.problem = one_line(problem)
        super().__init__(f"{self.where}: {self.problem}")


class StageFailed(SvrbenchError):
    """A stage (method, estimate, render) ran on valid input but gave no usable result."""


class MethodFailed(StageFailed):
    """A method could not produce a mesh for this input; the message says why (one paragraph)."""


class MethodTimeout(StageFailed):
    """A method ran past its time limit (seconds in the message) and was killed."""


class EstimationFailed(StageFailed):
    """An estimate (e.g. One-2-3-45's elevation search) did not converge; the message says why."""


class WeightsUnavailable(SvrbenchError):
    """A checkpoint file is absent. ``path`` is the first expected location, ``detail`` the reason text."""

    reason = "weights-unavailable"

    def __init__(self, path: Path | str, detail: str | None = None):
        self.path = Path(path)
        self.detail = detail or f"missing weights file {self.path}"
        super().__init__(self.detail)


class RequirementsMissing(SvrbenchError):
    """A method's repository, environment or checkpoints are not there (status ``skipped``); the
    message says exactly what is missing and how to get it (nothing is downloaded)."""

    reason = "requirements-missing"


def status_of(exc: BaseException) -> str:
    """The record status an exception maps to: ``timeout`` | ``skipped`` | ``failed``."""
    if isinstance(exc, MethodTimeout):
        return "timeout"
    return "skipped" if isinstance(exc, RequirementsMissing) else "failed"
