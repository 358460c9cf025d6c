"""The one error type for bad input: a file (or key) and what is wrong with it, on one line."""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input. ``str(err)`` is ``"<where>: <problem>"``, fit for one stderr line."""

    def __init__(self, where: object, problem: str):
        self.where = str(where)
        self.problem = " ".join(str(problem).split())
        super().__init__(f"{self.where}: {self.problem}")
