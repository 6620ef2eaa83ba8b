"""The command's signal handler: a KeyboardInterrupt in ordinary code, deferred out of llvmlite."""

from __future__ import annotations

import os
import signal
import sys
import threading

import pytest

from dmfftc import interrupts

_FAKE_LLVMLITE = os.path.join(os.sep, "site-packages", "llvmlite", "binding", "fake.py")


def _call_from(filename: str, fn):
    """Call ``fn(frame)`` from a frame whose code claims to live in ``filename``."""
    namespace: dict = {}
    source = "def inner(fn, getframe):\n    return fn(getframe())\n"
    exec(compile(source, filename, "exec"), namespace)
    return namespace["inner"](fn, sys._getframe)


def test_signal_in_ordinary_code_raises_keyboard_interrupt():
    with pytest.raises(KeyboardInterrupt):
        _call_from(__file__, lambda frame: interrupts._handler(signal.SIGUSR1, frame))


def test_signal_inside_llvmlite_is_delivered_again_later_not_raised():
    seen = threading.Event()
    previous = signal.signal(signal.SIGUSR1, lambda signum, frame: seen.set())
    try:
        # no KeyboardInterrupt inside the (fake) ctypes callback of llvmlite ...
        try:
            _call_from(_FAKE_LLVMLITE, lambda frame: interrupts._handler(signal.SIGUSR1, frame))
        except KeyboardInterrupt:
            pytest.fail("raised inside llvmlite: ctypes drops it and LLVM crashes")
        # ... but the same signal again, once the main thread runs ordinary code
        for _ in range(200):  # up to 2 s
            if seen.wait(0.01):
                break
        assert seen.is_set(), "the deferred signal was never delivered again"
    finally:
        signal.signal(signal.SIGUSR1, previous)


def test_interruptible_restores_the_previous_handlers():
    # known handlers first: a test process started in the background has SIGINT ignored
    saved = (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT))
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with interrupts.interruptible():
            assert signal.getsignal(signal.SIGTERM) is interrupts._handler
            assert signal.getsignal(signal.SIGINT) is interrupts._handler
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGTERM, saved[0])
        signal.signal(signal.SIGINT, saved[1])


def test_an_ignored_ctrl_c_stays_ignored():
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with interrupts.interruptible():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) is interrupts._handler
    finally:
        signal.signal(signal.SIGINT, previous)
