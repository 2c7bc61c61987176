"""The few exception types a person can cause, each with the exit code the CLI returns for it.

Library code raises these; only the CLI turns them into one printed line and an exit code
(0 ok, 1 failure, 2 usage or bad input, 3 finished but lossy).
"""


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
