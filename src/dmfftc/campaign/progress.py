"""Progress of a campaign on stderr: a tqdm bar on a terminal, plain lines in a log.

On a terminal the bar redraws in place (``\\r``). Written to a file or pipe (``dmfftc
sweep ... 2>log``) it prints one complete line at most every :data:`LOG_INTERVAL`
seconds and at the end, so a log never holds one long line of carriage returns.
"""

from __future__ import annotations

import time
from typing import IO, Any

from tqdm import tqdm

__all__ = ["LOG_INTERVAL", "Progress"]

#: Seconds between two progress lines when stderr is not a terminal.
LOG_INTERVAL = 10.0


def _is_terminal(stream: IO[str]) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # closed, or not a real file
        return False


class Progress:
    """Episodes done out of ``total`` (``done`` of them already in the results file).

    Args:
        total: episodes in the campaign (done before and to do now).
        done: episodes already done when the campaign (re)starts.
        stream: where to write (stderr).
    """

    def __init__(self, total: int, done: int, stream: IO[str]) -> None:
        self.total, self.done, self.stream = total, done, stream
        self._bar: Any = None
        self._start = time.perf_counter()
        self._last = -float("inf")
        self._first = done
        if _is_terminal(stream):
            self._bar = tqdm(
                total=total, initial=done, unit="episode", file=stream, dynamic_ncols=True,
                smoothing=0.1,
            )  # fmt: skip

    def update(self, n: int) -> None:
        """``n`` more episodes are done."""
        self.done += n
        if self._bar is not None:
            self._bar.update(n)
            if self.done >= self.total:
                self._bar.close()
            return
        now = time.perf_counter()
        if now - self._last < LOG_INTERVAL and self.done < self.total:
            return
        self._last = now
        elapsed = now - self._start
        line = tqdm.format_meter(
            self.done, self.total, elapsed, unit="episode", initial=self._first, ncols=80
        )
        self.stream.write(line.replace("\r", "") + "\n")
        self.stream.flush()

    def close(self) -> None:
        """Finish the bar (also when the campaign stops early)."""
        if self._bar is not None:
            self._bar.close()
