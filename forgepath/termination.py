"""SIGTERM and SIGHUP end a command the way Ctrl-C does: cleaned up, with a message and 128 + N.

A cell's supervisor, ``docker stop``, systemd, a batch scheduler and ``timeout`` stop a job
with SIGTERM; a closed terminal sends SIGHUP. Python's default for both is to die at once, so
the output folder being written stayed behind under its hidden temporary name, the video
encoder got half a frame, and nothing said why. Raised as an interrupt, they unwind through the
same ``finally`` blocks as Ctrl-C: the temporary folder is removed (the old output, if any, is
left as it was), a sweep keeps its finished runs for the next start, and the exit status is the
shell's convention for a signal, 128 + its number (143 for SIGTERM).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

INTERRUPTED = 128 + int(signal.SIGINT)  # 130, Ctrl-C
TERMINATING_SIGNALS = tuple(s for s in (getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None)) if s)


class Terminated(KeyboardInterrupt):
    """The command was asked to stop by a signal other than Ctrl-C (SIGTERM, SIGHUP)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signum).name


def interrupt_exit_code(exc: KeyboardInterrupt) -> int:
    """128 + the signal's number: 130 for Ctrl-C, 143 for SIGTERM, 129 for SIGHUP."""
    return 128 + exc.signum if isinstance(exc, Terminated) else INTERRUPTED


def interrupt_reason(exc: KeyboardInterrupt) -> str:
    """'interrupted', or 'terminated by SIGTERM': the first words of the command's last line."""
    return f"terminated by {exc.signal_name}" if isinstance(exc, Terminated) else "interrupted"


def _raise_terminated(signum: int, _frame) -> None:
    raise Terminated(signum)


@contextmanager
def terminating_signals_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise `Terminated` in the main thread.

    Python runs the handler between bytecodes, so a signal that arrives while C code runs (a
    simulation's C loop, a plan's TOPP-RA solve) takes effect when it returns or calls back
    into Python. A signal the process was told to ignore keeps being ignored (``nohup`` sets
    SIGHUP so: a sweep started with it goes on when the terminal closes), and so does one a
    program embedding forgepath handles itself. Elsewhere than the main thread (no handler can
    be set there) the block runs with the signals' handling unchanged. The previous handlers
    are restored on exit.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    defaults = [s for s in TERMINATING_SIGNALS if signal.getsignal(s) is signal.SIG_DFL]
    previous = {s: signal.signal(s, _raise_terminated) for s in defaults}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
