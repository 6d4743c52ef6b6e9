"""SIGINT and SIGTERM as one request to stop a run: stop soon, keep the finished chunks, say how to resume.

The default SIGINT handling raises KeyboardInterrupt wherever Python happens to be, which during a JAX
compile can be inside a callback or finaliser that swallows it (the run carried on), and a second ^C
raised inside the cleanup (a JAX traceback, the resume hint lost). Here instead:

- the first signal raises KeyboardInterrupt at once (as ^C always did: a chunk can take minutes), and is
  also remembered, so that if something swallowed it the runner raises it again at its next safe point
  (`checkpoint`, between chunks);
- inside `shielded()` (writing a chunk or the manifest, and the cleanup after an interrupt) a signal is
  only remembered, and raised when the shielded block ends (or not at all while the run is already
  stopping): a second ^C can never break the cleanup or the message;
- SIGTERM does the same as SIGINT (the CLI then exits 143 rather than 130).

`handling()` is for the CLI's commands (the runner in a library or a test keeps Python's own handlers,
and then `checkpoint` and `shielded` change nothing).
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _State:
    def __init__(self) -> None:
        self.received: int | None = None  # the first signal's number
        self.count = 0
        self.shield_depth = 0
        self.stopping = False  # the run is cleaning up after an interrupt: never raise again

    def reset(self) -> None:
        self.__init__()


_state = _State()


def _handle(signum, frame) -> None:
    _state.count += 1
    if _state.received is None:
        _state.received = signum
    if _state.shield_depth or _state.stopping:
        return
    raise KeyboardInterrupt


@contextmanager
def handling() -> Iterator[None]:
    """Handle SIGINT and SIGTERM as above inside the block (even where the parent process ignores SIGINT);
    the previous handlers come back after it."""
    _state.reset()
    previous = {s: signal.signal(s, _handle) for s in SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def exit_status() -> int:
    """The exit status for a run stopped by the signal received: 130 (SIGINT), 143 (SIGTERM)."""
    return 128 + (_state.received or signal.SIGINT)


def received() -> int | None:
    """The first signal received since handling() began (SIGINT or SIGTERM), or None."""
    return _state.received


def checkpoint() -> None:
    """Raise KeyboardInterrupt if a stop was asked for and has not been acted on (a safe point)."""
    if _state.received is not None and not _state.stopping:
        raise KeyboardInterrupt


def stopping() -> None:
    """The run is stopping: from now on signals are only counted (the cleanup and message run through)."""
    _state.stopping = True


@contextmanager
def shielded() -> Iterator[None]:
    """A block a signal must not break (a signal arriving in it is raised when it ends)."""
    _state.shield_depth += 1
    try:
        yield
    finally:
        _state.shield_depth -= 1
    if not _state.shield_depth:
        checkpoint()
