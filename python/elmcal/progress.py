"""Progress of long jobs, for people watching a terminal.

One protocol everywhere, the C++ one (``CalibrateOptions.progress``): a callable
``progress(stage: str, fraction: float)`` that the services call as they go (``fraction`` of the
whole job done, 0..1). The services never print; the CLI passes a :class:`Progress`:

- on a terminal, a tqdm bar on stderr (the stage as its description);
- otherwise (a log, a pipe, CI), one plain line per stage on stderr;
- nothing with ``quiet``. Never anything on stdout (``--json`` output stays clean).
Jobs done within ``delay_s`` (0.3 s) write no lines: only long jobs talk into a log; a bar shows
from the first stage and is cleared at the end, so the result starts on a clean line.
"""
from __future__ import annotations

import os
import sys
import time
from typing import Callable, Optional, TextIO

#: The type of a progress callback: (stage, fraction of the whole job done in 0..1).
ProgressFn = Callable[[str, float], None]


def notify(progress: Optional[ProgressFn], stage: str, fraction: float) -> None:
    """Call progress if there is one (what the services use)."""
    if progress is not None:
        progress(stage, min(1.0, max(0.0, float(fraction))))


class Progress:
    """A progress callback for the CLI: a bar on a terminal, plain lines otherwise, or nothing.

    Use as a context manager (the bar is closed at the end) and pass the object itself as the
    ``progress`` argument of a service."""

    def __init__(self, job: str, quiet: bool = False, stream: Optional[TextIO] = None, bar: Optional[bool] = None,
                 delay_s: float = 0.3):
        self.job = job
        self.delay_s = delay_s
        self._shown = None  # the last stage printed (plain lines)
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.bar = (hasattr(self.stream, "isatty") and self.stream.isatty()) if bar is None else bar
        self._tqdm = None
        self._stage = None
        self._t0 = time.perf_counter()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __call__(self, stage: str, fraction: float) -> None:
        if self.quiet:
            return
        if self.bar:  # from the first stage (a quick job's bar is cleared at the end: nothing stays)
            self._bar(stage, fraction)
        elif self.elapsed_s < self.delay_s:  # a quick job writes no lines into a log
            pass
        elif stage != self._shown:
            print(f"  ... {self.job}: {stage}", file=self.stream, flush=True)
            self._shown = stage
        self._stage = stage

    def _bar(self, stage: str, fraction: float) -> None:
        if self._tqdm is None:
            from tqdm import tqdm

            try:  # a terminal that reports no size (a bare pty) gets 80 x 24 (tqdm hides bars below row 0)
                size = os.get_terminal_size(self.stream.fileno())
            except (OSError, ValueError, AttributeError):
                size = os.terminal_size((0, 0))
            self._tqdm = tqdm(total=1000, file=self.stream, leave=False, dynamic_ncols=size.columns > 0,
                              ncols=None if size.columns > 0 else 80, nrows=None if size.lines > 0 else 24,
                              bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining}")
        if stage != self._stage:
            self._tqdm.set_description_str(f"{self.job}: {stage}", refresh=False)
        self._tqdm.n = int(round(1000 * min(1.0, max(0.0, fraction))))
        self._tqdm.refresh()

    def close(self) -> None:
        if self._tqdm is not None:
            self._tqdm.close()
            self._tqdm = None

    @property
    def elapsed_s(self) -> float:
        return time.perf_counter() - self._t0
