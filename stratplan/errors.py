"""Errors that the command line reports in one line (exit code 2), without a traceback."""
from __future__ import annotations

__all__ = ["StratplanError", "SpecError", "PlanningError", "UsageError", "OutOfTime"]


class StratplanError(Exception):
    """Base class: a problem with the user's input or request, reported as one line."""

    exit_code = 2

    def __init__(self, message: str, source: str | None = None, line: int | None = None,
                 column: int | None = None):
        super().__init__(message)
        self.message = message
        self.source = source
        self.line = line
        self.column = column

    def __str__(self) -> str:
        where = ""
        if self.source:
            where = str(self.source)
            if self.line is not None:
                where += f":{self.line}"
                if self.column is not None:
                    where += f":{self.column}"
            where += ": "
        return where + self.message


class SpecError(StratplanError):
    """A robot file (or a value in it) is malformed."""


class UsageError(StratplanError):
    """A command-line argument or API argument is malformed."""


class PlanningError(StratplanError):
    """The problem cannot be planned as posed (singular path, order too low, ...)."""


class OutOfTime(PlanningError):
    """The time limit ran out in symbolic work (a plan's preparation, a check's brackets)."""
