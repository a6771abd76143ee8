"""Progress display for every loop a person waits for: a tqdm bar on a terminal, plain lines in a log.

When standard output is a terminal, `bar` is tqdm's bar (on standard error, as always). When it is not (a log
file, CI, ``nohup``), a bar redrawn in place is useless, so `bar` prints a plain line to standard output
instead: one when the loop starts, one every `INTERVAL_S` seconds while it runs (whether or not it advanced,
so a log never stays silent through a long step) and one when it ends::

    [narrated] videos: 3/14 (21%), 0m42s elapsed, about 2m34s left

One daemon thread ("heartbeat") wakes every second and lets each open `PlainProgress` print its line when
`INTERVAL_S` has passed; it holds the open ones weakly, so a bar abandoned mid-loop goes away with its loop.
Tests build a `PlainProgress` with a fake clock and call `tick` themselves.
"""

from __future__ import annotations

import sys
import threading
import time
import weakref
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TextIO

#: Seconds between two plain lines of a running loop.
INTERVAL_S = 30.0
#: What every plain line starts with (so a log's progress lines can be told from the rest).
PREFIX = "[narrated]"


def interactive(stream: TextIO | None = None) -> bool:
    """Whether `stream` (default standard output) is a terminal, where a redrawn bar can be shown."""
    stream = sys.stdout if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # a closed or replaced stream
        return False


def duration(seconds: float) -> str:
    """``1m05s`` for 65 seconds (``?`` for an unknown duration)."""
    if seconds is None or seconds != seconds or seconds < 0:
        return "?"
    seconds = int(round(seconds))
    return f"{seconds // 60}m{seconds % 60:02d}s"


class PlainProgress:
    """A progress counter that prints plain lines (start, every `interval` seconds, end) to `stream`.

    It has the parts of tqdm's interface that narrated uses: iteration over `iterable`, `update`, `close`,
    and use as a context manager; and `set` for a position that jumps (a fraction of a stage).

    Args:
        iterable: what to iterate over (optional).
        total: how many steps make the whole (None: unknown, no estimate of the time left).
        desc: what is counted, first on each line.
        initial: steps already done (a resumed run).
        unit: printed after the counts when it is not "it"; "%" prints only the percentage of `total` done.
        interval: seconds between lines while running.
        stream: where lines go (default: standard output at the time of each line).
        clock: seconds, monotonic (a fake one in tests).
        expected_s: the whole loop's expected seconds, for the time left before anything is done (None: unknown).
        note: text at the end of the lines (replaced by `set`'s).
        heartbeat: register with the heartbeat thread, so lines come even when nothing advances.
    """

    def __init__(self, iterable: Iterable | None = None, *, total: float | None = None, desc: str = "",
                 initial: float = 0, unit: str = "it", interval: float = INTERVAL_S, stream: TextIO | None = None,
                 clock: Callable[[], float] = time.monotonic, expected_s: float | None = None, note: str = "",
                 heartbeat: bool = True) -> None:
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)
        self.iterable, self.total, self.desc, self.unit = iterable, total, desc, unit
        self.n = self._start_n = initial
        self.interval, self._stream, self._clock, self.expected_s = interval, stream, clock, expected_s
        self.note = note
        self.closed = False
        self._lock = threading.Lock()
        self._began = self._last = clock()
        self._moved = 0.0  # seconds from the start to the last change of `n`
        self._emit("started")
        if heartbeat:
            _register(self)

    # -- tqdm's interface ---------------------------------------------------------------------------------

    def __iter__(self) -> Iterator[Any]:
        try:
            for item in self.iterable if self.iterable is not None else ():
                yield item
                self.update(1)
        finally:
            self.close()

    def __enter__(self) -> PlainProgress:
        return self

    def __exit__(self, kind: type | None, *exc: object) -> None:
        self.close("done" if kind is None else "stopped")

    def update(self, n: float = 1) -> None:
        """Count `n` more steps; print a line if `interval` has passed since the last."""
        self.set(self.n + n)

    def set(self, n: float, note: str | None = None) -> None:
        """Move to step `n` (and replace the line's trailing note); print a line if `interval` has passed."""
        with self._lock:
            if n != self.n:
                self._moved = self._clock() - self._began
            self.n = n
            if note is not None:
                self.note = note
        self.tick()

    def close(self, state: str = "done") -> None:
        """Print the final line (once); `state` "stopped" says the loop ended without finishing."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
        self._emit(state)

    # -- the plain lines ----------------------------------------------------------------------------------

    def tick(self) -> None:
        """Print the current line if `interval` seconds have passed since the last one."""
        if not self.closed and self._clock() - self._last >= self.interval:
            self._emit("")

    def line(self, state: str = "") -> str:
        """The line as it would be printed now; `state` is "started", "done", "stopped" or "" (running)."""
        elapsed = self._clock() - self._began
        counts = self._counts()
        parts = [": ".join(part for part in (self.desc, counts) if part)]
        if state == "started":
            parts.append("started")
        elif state in ("done", "stopped"):
            parts.append(f"{state} {'in' if state == 'done' else 'after'} {duration(elapsed)}")
        else:
            parts.append(f"{duration(elapsed)} elapsed")
            left = self.left(elapsed)
            if left is None and self.expected_s is not None:
                parts.append(f"past its estimate of {duration(self.expected_s)}, nothing reported yet")
            elif self.total is not None or self.expected_s is not None:
                parts.append(f"about {duration(left)} left")
        if self.note:
            parts.append(self.note)
        return f"{PREFIX} " + ", ".join(parts)

    def left(self, elapsed: float) -> float | None:
        """Seconds left at the pace until the last step (less the time since it); before anything is done, what
        `expected_s` leaves (None: unknown, or past `expected_s`)."""
        done = self.n - self._start_n
        if self.total is None or done <= 0 or self._moved <= 0:
            return self.expected_s - elapsed if self.expected_s is not None and elapsed < self.expected_s else None
        return max(0.0, self._moved / done * max(0.0, self.total - self.n) - (elapsed - self._moved))

    def _counts(self) -> str:
        if self.unit == "%" and self.total:  # a fraction of the whole (a stage that reports how far it is)
            return f"{100 * self.n / self.total:.0f}%"
        unit = "" if self.unit == "it" else f" {self.unit}"
        if self.total is None:  # a count without a whole; nothing at all for a plain heartbeat
            return f"{_number(self.n)}{unit}" if self.n else ""
        percent = f" ({100 * self.n / self.total:.0f}%)" if self.total else ""
        return f"{_number(self.n)}/{_number(self.total)}{unit}{percent}"

    def _emit(self, state: str) -> None:
        with self._lock:
            self._last = self._clock()
            text = self.line(state)
        stream = sys.stdout if self._stream is None else self._stream
        with _PRINT_LOCK:
            print(text, file=stream, flush=True)


def bar(iterable: Iterable | None = None, *, total: float | None = None, desc: str = "", disable: bool = False,
        leave: bool = True, initial: float = 0, unit: str = "it"):
    """A progress bar over `iterable` (or counted with ``update``): tqdm on a terminal, `PlainProgress` lines
    otherwise, nothing when `disable` (then it is tqdm's disabled bar, which costs nothing)."""
    if disable or interactive():
        from tqdm import tqdm

        return tqdm(iterable, total=total, desc=desc, disable=disable, leave=leave, initial=initial, unit=unit)
    return PlainProgress(iterable, total=total, desc=desc, initial=initial, unit=unit)


def _number(value: float) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


# -- the heartbeat ----------------------------------------------------------------------------------------

_PRINT_LOCK = threading.Lock()
_OPEN: weakref.WeakSet[PlainProgress] = weakref.WeakSet()
_STARTED = threading.Event()


def _register(progress: PlainProgress) -> None:
    _OPEN.add(progress)
    if not _STARTED.is_set():
        _STARTED.set()
        threading.Thread(target=_beat, name="narrated-progress", daemon=True).start()


def _beat() -> None:
    while True:
        time.sleep(1.0)
        for progress in list(_OPEN):
            if progress.closed:
                _OPEN.discard(progress)
            else:
                progress.tick()
