"""SIGINT and SIGTERM during a run: deferred, then answered at a tick boundary.

A signal that Python turns into an exception lands wherever the main thread happens to
be, which during a run is most often inside an FMU's Python code (pythonfmu runs the
models in the host's interpreter): the FMU's call fails and the FMU is blamed. While a
run is in progress the master's handler only notes the signal and asks the stepping
loop to return before its next tick; the master then stops there, with every table
complete up to that tick. Handlers can only be installed in the main thread: a run in
another thread (a Dask worker's) keeps the process's handlers.
"""
import signal
import threading

from orchestrator import stepping

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class DeferredSignals:
    """Context manager: `signal` is the first SIGINT or SIGTERM received inside it."""

    def __init__(self):
        self.signal = None
        self._previous = {}

    def _note(self, signum, frame):
        if self.signal is None:
            self.signal = signum
        stepping.request_stop()

    def __enter__(self):
        stepping.request_stop(False)
        if threading.current_thread() is threading.main_thread():
            for signum in SIGNALS:
                self._previous[signum] = signal.signal(signum, self._note)
        return self

    def __exit__(self, *exc):
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        stepping.request_stop(False)
        return False

    @property
    def name(self):
        return signal.Signals(self.signal).name if self.signal else None
