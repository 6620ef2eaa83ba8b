"""SIGTERM and Ctrl-C for the ``dmfftc`` command: unwind as ``KeyboardInterrupt``, but never
inside LLVM.

Python runs a signal handler between two bytecodes of the main thread, wherever it is. When
that is a ``ctypes`` callback of llvmlite (numba loading a cached kernel calls back into
Python to hand LLVM its object code), an exception raised there is printed and dropped by
``ctypes``, LLVM goes on with a half-made buffer, and the process dies of a segmentation
fault (seen: exit −11 for a SIGTERM during ``dmfftc reproduce``'s first kernel load). So
the handler looks at the interrupted frames first: inside llvmlite it does not raise but
sends the same signal again a little later, from a timer thread, until the main thread is
back in ordinary code, where the ``KeyboardInterrupt`` unwinds and removes temporary
folders as usual.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator
from types import FrameType

__all__ = ["RETRY_S", "forget_handled_interrupt", "interruptible"]

RETRY_S = 0.02
"""Delay before a deferred signal is delivered again [s]."""

_LLVMLITE = f"{os.sep}llvmlite{os.sep}"


def _inside_llvm(frame: FrameType | None) -> bool:
    """Whether any frame of the interrupted stack is llvmlite's (a ``ctypes`` callback)."""
    while frame is not None:
        if _LLVMLITE in frame.f_code.co_filename:
            return True
        frame = frame.f_back
    return False


def _handler(signum: int, frame: FrameType | None) -> None:
    if _inside_llvm(frame):
        timer = threading.Timer(RETRY_S, os.kill, (os.getpid(), signum))
        timer.daemon = True
        timer.start()
        return
    raise KeyboardInterrupt


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """Within: SIGTERM and SIGINT raise ``KeyboardInterrupt`` (deferred out of LLVM).

    The previous handlers are restored on exit. Outside the main thread (an in-process
    caller's worker thread) signals cannot be handled and nothing is changed; an ignored
    signal stays ignored, and a handler installed outside Python is left in place.
    """
    previous: dict[int, object] = {}
    for sig in (signal.SIGTERM, signal.SIGINT):
        current = signal.getsignal(sig)
        if current is signal.SIG_IGN or current is None:
            # ignored (Ctrl-C in a shell's background job), or a handler installed outside
            # Python (an embedding host), which could not be put back: left as it is
            continue
        try:
            previous[sig] = signal.signal(sig, _handler)
        except ValueError:  # not the main thread
            break
    try:
        yield
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)  # type: ignore[arg-type]


def forget_handled_interrupt() -> None:
    """Clear CPython's record of a ``KeyboardInterrupt`` that left code run from a string.

    CPython (3.11.7, 3.12.1 and 3.13.0 checked; bpo-1054041) makes ``python -m`` exit by
    SIGINT (exit status -2 to a parent, not the command's 130) when a flag says a
    ``KeyboardInterrupt`` went unhandled. An ``exec`` or ``eval`` of a *source string* sets
    that flag when a ``KeyboardInterrupt`` leaves it, even one caught further up, and numba
    and ``dataclasses`` build functions that way. So a SIGTERM or Ctrl-C that landed in one
    (seen in CI, ``dmfftc reproduce`` stopped in its first second) made the command die by
    SIGINT after it had removed its temporary folder, printed ``dmfftc: interrupted`` and
    returned 130. The C function that runs a source string clears the flag when it starts,
    so running an empty one clears it. Called where the interrupt is handled: an interrupt
    that reached :func:`dmfftc.cli.main`'s handler was handled there (it calls this), whoever
    called ``main``: the ``dmfftc`` command, ``python -m dmfftc`` or a user's script.
    """
    exec("pass")  # a source string on purpose (see above), not a code object
