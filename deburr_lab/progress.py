"""What a command tells its user on stderr: progress of long work, then one summary line.

Long work (the profiles of a scan, the scans of a batch, the sections of a sweep) shows a tqdm bar
when stderr is a terminal; when it is not (a log file, a pipe, a cell controller), one plain line
per 10 % of the work or per 30 s, whichever comes first, so a multi-minute run is never silent.
Every command ends with one line such as ``550 profiles, 548 fitted, 19 burrs, max 1.31 mm, 1.0 s``;
``--quiet`` turns both off (issue 16 req 3).

Library functions take ``progress`` (None, a bool or a :class:`Reporter`) and open their bar with
:func:`progress_bar`, so a command decides once how its work is shown and the engines never test
for a terminal themselves.

>>> import io
>>> out = io.StringIO()
>>> rep = Reporter("scan", stream=out, terminal=False, clock=iter(range(100)).__next__)
>>> with rep.bar(4, unit="profile") as bar:
...     for _ in range(4):
...         bar.update(1)
>>> print(out.getvalue().strip())
deburr-lab scan: 1/4 profiles (25 %), 2 s
deburr-lab scan: 2/4 profiles (50 %), 3 s
deburr-lab scan: 3/4 profiles (75 %), 4 s
deburr-lab scan: 4/4 profiles (100 %), 5 s
>>> Summary(550, 548, 19, 1.3149, 1.04).line()
'550 profiles, 548 fitted, 19 burrs, max 1.31 mm, 1.0 s'
"""
from __future__ import annotations

import contextvars
import math
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass

__all__ = ['Reporter', 'Summary', 'progress_bar', 'progress_iter', 'collect_summaries', 'LINE_FRACTION',
           'LINE_SECONDS']

#: Off a terminal, a progress line every this fraction of the work (issue 16 req 3) ...
LINE_FRACTION = 0.10

#: ... or every this many seconds, whichever comes first (issue 16 req 3).
LINE_SECONDS = 30.0

PROG = "deburr-lab"


def _plural(n, word):
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


@dataclass(frozen=True)
class Summary:
    """The closing line of a command: what was processed and found, and how long it took.

    Parameters
    ----------
    n_profiles, n_fitted, n_burrs : int
        Profiles read, profiles that got a model, burr segments found.
    max_height_mm : float
        Height of the highest burr, mm (NaN when there is none).
    seconds : float
        Wall time of the command, s.
    """

    n_profiles: int
    n_fitted: int
    n_burrs: int
    max_height_mm: float
    seconds: float

    def line(self):
        """``550 profiles, 548 fitted, 19 burrs, max 1.31 mm, 1.0 s`` (no ``max`` without burrs)."""
        parts = [_plural(int(self.n_profiles), "profile"), f"{int(self.n_fitted)} fitted",
                 _plural(int(self.n_burrs), "burr")]
        if math.isfinite(self.max_height_mm):
            parts.append(f"max {self.max_height_mm:.2f} mm")
        parts.append(f"{self.seconds:.1f} s")
        return ", ".join(parts)

    def to_dict(self):
        return {"n_profiles": int(self.n_profiles), "n_fitted": int(self.n_fitted),
                "n_burrs": int(self.n_burrs), "max_height_mm": float(self.max_height_mm),
                "seconds": float(self.seconds)}


# Summaries reported inside a collect_summaries() block also land in its list: the batch runs a
# command with --quiet in a worker and takes its numbers from here (one context per thread).
_COLLECTORS = contextvars.ContextVar("deburr_lab_summary_collectors", default=())


@contextmanager
def collect_summaries():
    """Collect every :class:`Summary` that :meth:`Reporter.finish` reports inside the block.

    Yields
    ------
    list of Summary
    """
    found = []
    token = _COLLECTORS.set(_COLLECTORS.get() + (found,))
    try:
        yield found
    finally:
        _COLLECTORS.reset(token)


class Reporter:
    """How one command reports on stderr: progress bars or lines, and its summary line.

    Parameters
    ----------
    command : str
        Command name, the prefix of progress lines (``deburr-lab scan: ...``).
    quiet : bool
        Report nothing (``--quiet``); summaries still reach :func:`collect_summaries`.
    stream : file, optional
        Where to write (default ``sys.stderr`` at the time of writing).
    terminal : bool, optional
        Force bar (True) or line (False) mode; default: whether ``stream`` is a terminal.
    clock : callable, optional
        Seconds, monotonic (default :func:`time.perf_counter`); tests pass a fake one.
    """

    def __init__(self, command, quiet=False, stream=None, terminal=None, clock=None):
        self.command = command
        self.quiet = bool(quiet)
        self._stream = stream
        self._terminal = terminal
        self.clock = clock or time.perf_counter
        self.start = self.clock()

    @classmethod
    def from_args(cls, args, command=None):
        """The reporter of a parsed command line (``args.quiet``, ``args.command``)."""
        return cls(command or getattr(args, "command", None) or PROG,
                   quiet=getattr(args, "quiet", False))

    @property
    def stream(self):
        return self._stream if self._stream is not None else sys.stderr

    @property
    def terminal(self):
        if self._terminal is not None:
            return self._terminal
        isatty = getattr(self.stream, "isatty", None)
        try:
            return bool(isatty and isatty())
        except ValueError:      # a closed stream
            return False

    def elapsed(self):
        return self.clock() - self.start

    def bar(self, total, unit="profile", desc=None):
        """A progress bar over ``total`` items (``update(n)``, a context manager)."""
        if self.quiet:
            return _NullBar()
        if self.terminal:
            from tqdm import tqdm

            return tqdm(total=total, unit=unit, desc=desc, leave=False, file=self.stream)
        return _LineBar(self, total, unit, desc)

    def line(self, text):
        """Write one line (nothing when quiet)."""
        if not self.quiet:
            print(text, file=self.stream, flush=True)

    def finish(self, summary):
        """Report the command's closing :class:`Summary` (or a plain text line) and return it."""
        if isinstance(summary, Summary):
            for found in _COLLECTORS.get():
                found.append(summary)
            self.line(summary.line())
        else:
            self.line(str(summary))
        return summary


class _NullBar:
    def update(self, n=1):
        pass

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _LineBar(_NullBar):
    """One line per :data:`LINE_FRACTION` of ``total`` or per :data:`LINE_SECONDS`."""

    def __init__(self, reporter, total, unit, desc):
        self.reporter, self.total, self.unit = reporter, max(int(total or 0), 0), unit
        self.label = f"{PROG} {reporter.command}" + (f" ({desc})" if desc else "")
        self.n = 0
        self.last_step = 0
        self.last_time = reporter.clock()

    def update(self, n=1):
        self.n += n
        now = self.reporter.clock()
        step = int(self.n * (1.0 / LINE_FRACTION) // self.total) if self.total else 0
        if step > self.last_step or now - self.last_time >= LINE_SECONDS:
            self.last_step, self.last_time = step, now
            self._write(now)

    def _write(self, now):
        done = f"{self.n}/{self.total} {self.unit}s" if self.total else f"{self.n} {self.unit}s"
        pct = f" ({100 * self.n / self.total:.0f} %)" if self.total else ""
        self.reporter.line(f"{self.label}: {done}{pct}, {now - self.reporter.start:.0f} s")


def progress_bar(progress, total, unit="profile", desc=None, min_total=0):
    """The bar a library function opens for ``progress`` over ``total`` items.

    Parameters
    ----------
    progress : Reporter, bool or None
        A :class:`Reporter` (a command's choice: bar on a terminal, lines elsewhere, nothing when
        quiet); True: a tqdm bar; False: nothing; None: a tqdm bar only on a terminal and for
        more than ``min_total`` items (library calls from notebooks and tests stay silent).
    total : int
    unit, desc : str, optional
    min_total : int, optional

    Returns
    -------
    An object with ``update(n)``, usable as a context manager.
    """
    if isinstance(progress, Reporter):
        return progress.bar(total, unit=unit, desc=desc)
    if progress is False or (progress is None and total <= min_total):
        return _NullBar()
    from tqdm import tqdm

    return tqdm(total=total, unit=unit, desc=desc, leave=False,
                disable=None if progress is None else False)


def progress_iter(progress, iterable, total, unit="item", desc=None, min_total=0):
    """Yield from ``iterable``, advancing :func:`progress_bar` ``(progress, total, ...)`` after
    each item."""
    with progress_bar(progress, total, unit=unit, desc=desc, min_total=min_total) as bar:
        for item in iterable:
            yield item
            bar.update(1)
