"""A minimal progress bar on stderr: redrawn in place on a terminal; elsewhere (a log file, CI)
one line per tenth of the work, so logs stay short. Silent when ``enabled`` is False."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Generic, TextIO, TypeVar

T = TypeVar("T")

#: ``progress(done, total)``: a library function's report of its work, called with ``done`` 0
#: before the first step and again after each step (``done == total`` at the end).
ProgressCallback = Callable[[int, int], None]


class Progress(Generic[T]):
    """``for item in Progress(items, total=n, label="index"): ...`` draws ``label 3/10 [###  ]``."""

    def __init__(self, items: Iterable[T], *, total: int, label: str, enabled: bool = True,
                 stream: TextIO | None = None, width: int = 30) -> None:
        self.items, self.total, self.label = items, total, label
        self.enabled, self.width = enabled, width
        self.stream = sys.stderr if stream is None else stream
        self.start = time.monotonic()
        self.done = 0
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_tenth = -1

    def _draw(self, final: bool = False) -> None:
        if not self.enabled:
            return
        frac = self.done / self.total if self.total else 1.0
        if not self.tty:
            tenth = int(frac * 10)
            if final or tenth == self._last_tenth:
                return
            self._last_tenth = tenth
        filled = round(frac * self.width)
        elapsed = time.monotonic() - self.start
        eta = elapsed / self.done * (self.total - self.done) if self.done else 0.0
        line = (f"\r{self.label} {self.done}/{self.total} [{'#' * filled}"
                f"{' ' * (self.width - filled)}] {elapsed:6.1f}s"
                + (f" eta {eta:5.0f}s" if not final and self.done else ""))
        if not self.tty:
            line = line.lstrip("\r") + "\n"
        self.stream.write(line + ("\n" if final and self.tty else ""))
        self.stream.flush()

    def __iter__(self) -> Iterator[T]:
        self._draw()
        for item in self.items:
            yield item
            self.done += 1
            self._draw()
        self._draw(final=True)

    def report(self, done: int, total: int) -> None:
        """Draw ``done`` of ``total`` (a :data:`ProgressCallback`); the end is drawn when
        ``done`` reaches ``total``."""
        self.done, self.total = done, total
        self._draw()
        if done >= total:
            self._draw(final=True)


def progress_bar(label: str, *, enabled: bool = True, stream: TextIO | None = None
                 ) -> ProgressCallback:
    """A :data:`ProgressCallback` drawing the bar :class:`Progress` draws."""
    bar: Progress[Any] = Progress((), total=0, label=label, enabled=enabled, stream=stream)
    return bar.report
