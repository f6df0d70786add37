"""Progress of long work on standard error: a tqdm bar on a terminal, plain lines elsewhere.

A log file or a CI console gets plain lines instead of a stream of carriage returns: one at a
tenth of the work when at least :data:`LOG_INTERVAL` seconds have passed since the last
(``label: 40% (8000/20001 steps, 12.3 s)``), and a last one when the work ends if any was
printed. Work that ends within the interval prints nothing.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

__all__ = ["LOG_INTERVAL", "Progress"]

#: Seconds at least between two progress lines when standard error is not a terminal.
LOG_INTERVAL = 5.0


class Progress:
    """A progress report over ``total`` units; a context manager (closes on exit).

    Args:
        total: Units of work.
        desc: Label of the work.
        unit: Name of a unit (``"step"``, ``"run"``).
        enabled: ``False``: report nothing.
        stream: Where to write (default: standard error).
    """

    def __init__(
        self, total: int, desc: str, unit: str, *, enabled: bool = True, stream: TextIO | None = None
    ):
        self.total, self.desc, self.unit = int(total), desc, unit
        self.n = 0
        self._stream = stream or sys.stderr
        self._bar: Any = None
        self._next_tenth = 1
        self._enabled = enabled
        self._start = self._last = time.perf_counter()
        self._printed = False
        self._printed_n = -1
        self._postfix = ""
        if enabled and _isatty(self._stream):
            from tqdm import tqdm

            tqdm.monitor_interval = (
                0  # no monitor thread: a process with a thread cannot fork (mobman_pin.forked)
            )
            self._bar = tqdm(
                total=self.total, desc=desc, unit=unit, leave=False, mininterval=0.5, file=self._stream
            )

    def update(self, k: int = 1) -> None:
        """``k`` more units are done."""
        self.n += k
        if self._bar is not None:
            self._bar.update(k)
            return
        if not self._enabled or self.total <= 0:
            return
        tenth = (10 * self.n) // self.total
        if tenth >= self._next_tenth:
            self._next_tenth = tenth + 1
            now = time.perf_counter()
            if now - self._last >= LOG_INTERVAL:
                self._line(now)

    def _line(self, now: float) -> None:
        extra = f", {self._postfix}" if self._postfix else ""
        print(
            f"{self.desc}: {100 * self.n // max(self.total, 1)}% ({self.n}/{self.total} {self.unit}s{extra}, "
            f"{now - self._start:.1f} s)",
            file=self._stream,
            flush=True,
        )
        self._last, self._printed, self._printed_n = now, True, self.n

    def set_postfix(self, **values: Any) -> None:
        """Extra information shown with the progress (e.g. ``errors=2``)."""
        self._postfix = ", ".join(f"{k}={v}" for k, v in values.items())
        if self._bar is not None:
            self._bar.set_postfix(values, refresh=False)

    def close(self) -> None:
        """End the report (a terminal bar is removed)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif self._printed and self._enabled:
            if self._printed_n != self.n:  # the last line said less than what is done
                self._line(time.perf_counter())
            self._printed = False

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _isatty(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False
