"""The few exception types a person can cause, each with the exit code the CLI returns for it.

Library code raises these; only the CLI turns them into one printed line and an exit code
(0 ok, 1 failure, 2 usage or bad input, 3 finished but lossy).
"""

import reprlib
from typing import Any


class QuadcalError(Exception):
    """Base of every error the CLI reports as one line."""

    exit_code = 1


class InputError(QuadcalError):
    """Bad input: a missing file, a malformed value, an unknown option value."""

    exit_code = 2


class ProfileError(InputError):
    """A robot profile that fails validation; the message names the file and the key path."""


class BackendError(QuadcalError):
    """A backend that cannot start or stopped answering (unreachable robot, bad model)."""


class SolverFailed(QuadcalError):
    """A numerical solver that did not converge where its result was required."""


class SafetyStop(QuadcalError):
    """The safety layer stopped the run (NaN, a limit violation, stale data)."""


class Regression(QuadcalError):
    """A comparison of runs that crossed a `--fail-if` threshold."""


class LogError(QuadcalError):
    """A log that cannot be read at all."""

    exit_code = 2


class LossyLog(QuadcalError):
    """A log that was read only in part (truncated); what was read is still reported."""

    exit_code = 3


_BRIEF = reprlib.Repr()
_BRIEF.maxlevel, _BRIEF.maxlist, _BRIEF.maxtuple, _BRIEF.maxdict, _BRIEF.maxset = 2, 4, 4, 4, 4
_BRIEF.maxstring, _BRIEF.maxother, _BRIEF.maxlong = 40, 40, 40
BRIEF_CHARS = 60


def brief(value: Any) -> str:
    """A value for an error message: its repr, cut to at most BRIEF_CHARS characters without ever formatting
    the whole value (a value may be huge, or deeply nested)."""
    try:
        text = _BRIEF.repr(value)
    except ValueError:  # an int past Python's digit limit for str()
        text = f"<{type(value).__name__} too long to show>"
    return text if len(text) <= BRIEF_CHARS else text[:BRIEF_CHARS - 3] + "..."
