"""The sweep's progress output: a tqdm bar on a terminal, whole lines in a log."""

from __future__ import annotations

import io

import pytest

from dmfftc.campaign import progress as progress_mod
from dmfftc.campaign.progress import Progress


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_log_gets_whole_lines_without_carriage_returns(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(progress_mod, "LOG_INTERVAL", 0.0)  # a line per update
    log = io.StringIO()
    bar = Progress(total=1000, done=0, stream=log)
    for _ in range(1000):
        bar.update(1)
    bar.close()
    text = log.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert len(lines) == 1000
    assert max(len(s) for s in lines) <= 100  # each a short, complete line
    assert "1000/1000" in lines[-1]


def test_log_lines_are_rate_limited() -> None:
    log = io.StringIO()  # default interval: 10 s, far longer than this test
    bar = Progress(total=50, done=10, stream=log)
    for _ in range(40):
        bar.update(1)
    lines = log.getvalue().splitlines()
    assert len(lines) == 2  # the first update and the last one
    assert "11/50" in lines[0] and "50/50" in lines[1]


def test_terminal_gets_a_tqdm_bar() -> None:
    tty = _Tty()
    bar = Progress(total=20, done=5, stream=tty)
    for _ in range(15):
        bar.update(1)
    text = tty.getvalue()
    assert "\r" in text  # redrawn in place
    assert "20/20" in text and "episode" in text
