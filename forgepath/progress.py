"""Progress bars for the command line, built on the library's progress callbacks.

The library never prints: ``plan`` and ``simulate`` take ``progress=`` callbacks, and these
classes draw them as tqdm bars on stderr: hidden with -q, and when stderr is not a terminal
(a log file or CI), where -v's log lines say what is happening instead.
"""

from __future__ import annotations

import sys

from tqdm import tqdm


class PlanProgress:
    """``progress(done, total, what)`` of ``forgepath.plan`` as a bar over the segments."""

    def __init__(self, label: str, enabled: bool = True):
        self._bar: tqdm | None = None
        self._label = label
        self._enabled = enabled

    def __call__(self, done: int, total: int, what: str) -> None:
        if not self._enabled:
            return
        if self._bar is None:
            self._bar = tqdm(total=total, desc=self._label, unit="step", file=sys.stderr, disable=None)
        self._bar.set_postfix_str(what, refresh=False)
        self._bar.update(done - self._bar.n)
        if done >= total:
            self.close()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


class SimulationProgress:
    """``progress(t, duration)`` of ``forgepath.simulate`` as a bar over simulated seconds."""

    def __init__(self, label: str, enabled: bool = True):
        self._bar: tqdm | None = None
        self._label = label
        self._enabled = enabled

    def __call__(self, t: float, duration: float) -> None:
        if not self._enabled:
            return
        if self._bar is None:
            self._bar = tqdm(total=round(duration, 2), desc=self._label, unit="s sim", file=sys.stderr, disable=None,
                             bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s simulated [{elapsed}<{remaining}]")  # fmt: skip
        self._bar.update(round(t, 2) - self._bar.n)
        if t >= duration - 1e-9:
            self.close()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
