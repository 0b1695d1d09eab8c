"""The sweep's progress bar for the command line: runs done, pass / fail / error, runs per
minute and the time left (tqdm on stderr when it is a terminal, like the command line's other
bars; the library itself only calls ``progress(...)``)."""

from __future__ import annotations

import sys

from tqdm import tqdm

from .runner import SweepProgress


class SweepProgressBar:
    """``progress(SweepProgress)`` of ``run_sweep`` as a tqdm bar over the runs."""

    def __init__(self, label: str, enabled: bool = True):
        self._bar: tqdm | None = None
        self._label = label
        self._enabled = enabled

    def __call__(self, p: SweepProgress) -> None:
        if not self._enabled:
            return
        if self._bar is None:
            self._bar = tqdm(total=p.total, initial=p.skipped, desc=self._label, unit="run", file=sys.stderr,
                             disable=None, bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}{postfix}]")  # fmt: skip
        ran = p.done - p.skipped
        per_minute = 60.0 * ran / p.elapsed_s if p.elapsed_s > 0 else 0.0
        self._bar.set_postfix_str(f"{per_minute:.1f} runs/min, {p.passed} pass, {p.failed} fail, {p.errors} error",
                                  refresh=False)  # fmt: skip
        self._bar.update(p.done - self._bar.n)
        if p.done >= p.total:
            self.close()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
