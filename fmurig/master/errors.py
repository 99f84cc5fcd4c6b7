"""Errors of the orchestrator's interface: each carries one message naming the culprit."""


class InputError(Exception):
    """Malformed or unsafe input (archive, system description, parameters, command line).

    Raised before anything is instantiated; the CLI exits with status 2."""


class ValueRefused(InputError):
    """A value outside what its variable admits (min/max, 32-bit Integer, a step size)."""


class RunFailure(Exception):
    """A run stopped: an FMU error, a non-finite value or an interruption.

    Results recorded up to the failure are on disk; the CLI exits with status 1."""


class RunInterrupted(RunFailure):
    """A run stopped by SIGINT or SIGTERM at a tick boundary; `signal` is the number.

    Every table holds the rows up to that tick; the CLI exits with 128 + the signal."""

    def __init__(self, message, signal):
        super().__init__(message)
        self.signal = signal


class CheckpointRefused(InputError, RunFailure):
    """A checkpoint whose FMU states the components refuse when the run resumes from it
    (found only once they are instantiated): a run that failed, and input that was bad."""


class FmiCallError(Exception):
    """An FMI call answered with a status above warning; `function` and `status` name it
    (the message as FMPy's FMICallException words it)."""

    LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")

    def __init__(self, function, status):
        label = self.LABELS[status] if status in range(len(self.LABELS)) else "illegal return code"
        super().__init__(f"{function} failed with status {status} ({label}).")
        self.function = function
        self.status = status
