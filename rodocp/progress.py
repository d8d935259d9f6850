"""Progress reporting that suits where the output goes.

On a terminal, long work shows a tqdm bar. Into a log file, a bar's carriage-return updates
are noise, so the same call prints one line per 10 % instead (at most 11 lines per task).
``progress="bar"`` forces the bar (the CLI's ``--progress``), ``progress=False`` is silent.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import Literal, TypeVar

T = TypeVar("T")

#: what a ``progress`` argument may be: off, on (bar on a terminal, lines into a file), or
#: a bar wherever the output goes
Progress = bool | Literal["bar"]


def stderr_is_terminal() -> bool:
    """Whether stderr is an interactive terminal."""
    isatty = getattr(sys.stderr, "isatty", None)
    return bool(isatty and isatty())


class LineProgress:
    """A progress report of one line per 10 %, for output that is not a terminal.

    Has the part of tqdm's interface that rodocp uses: iteration, ``update`` and ``close``.
    """

    def __init__(self, iterable: Iterable[T] | None = None, *, total: int | None = None,
                 desc: str = "", unit: str = "it", step: float = 0.1) -> None:
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)  # type: ignore[arg-type]
        self.iterable, self.total, self.desc, self.unit = iterable, total, desc, unit
        self.n = 0
        self._step = step
        self._next = step
        self._t0 = time.perf_counter()
        self._closed = False

    def __iter__(self) -> Iterator[T]:
        for item in () if self.iterable is None else self.iterable:
            yield item
            self.update(1)
        self.close()

    def __enter__(self) -> LineProgress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def update(self, n: int = 1) -> None:
        """Count ``n`` more units done; print a line when a 10 % mark is passed."""
        self.n += n
        if not self.total:
            return
        fraction = self.n / self.total
        if fraction + 1e-12 >= self._next:
            while self._next <= fraction + 1e-12:
                self._next += self._step
            self._print(fraction)

    def close(self) -> None:
        """Finish the report (prints the final count if the last line did not)."""
        if self._closed:
            return
        self._closed = True
        if self.total is None and self.n:
            self._print(None)

    def _print(self, fraction: float | None) -> None:
        elapsed = time.perf_counter() - self._t0
        share = f"{100 * fraction:3.0f}% " if fraction is not None else ""
        total = f"/{self.total}" if self.total else ""
        print(f"{self.desc}: {share}({self.n}{total} {self.unit}, {elapsed:.0f} s)",
              file=sys.stderr, flush=True)


class _Silent(LineProgress):
    def _print(self, fraction: float | None) -> None:
        pass


def progress_bar(iterable: Iterable[T] | None = None, *, total: int | None = None,
                 desc: str = "", unit: str = "it", progress: Progress = True,
                 leave: bool = True):
    """A progress report for ``iterable`` (or for ``total`` units, advanced by ``update``).

    Parameters
    ----------
    iterable
        What to iterate over; None for a report driven by ``update(n)``.
    total
        Number of units (default: ``len(iterable)``).
    desc, unit
        Label and unit name.
    progress
        ``True``: a tqdm bar on a terminal, otherwise a line per 10 % on stderr;
        ``"bar"``: a tqdm bar wherever stderr goes; ``False``: nothing.
    leave
        Keep the finished bar on the terminal.

    Returns
    -------
    tqdm or LineProgress
        Iterable, with ``update(n)`` and ``close()``.
    """
    if progress not in (True, False, "bar"):
        raise ValueError(f"progress must be True, False or 'bar', got {progress!r}")
    if not progress:
        return _Silent(iterable, total=total, desc=desc, unit=unit)
    if progress == "bar" or stderr_is_terminal():
        from tqdm import tqdm

        return tqdm(iterable, total=total, desc=desc, unit=unit, leave=leave)
    return LineProgress(iterable, total=total, desc=desc, unit=unit)
