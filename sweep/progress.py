"""Progress of a run: a rich bar (variants/s, ETA) on a terminal, plain lines otherwise."""

from __future__ import annotations

import sys
import time
from typing import Protocol, TextIO

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TextColumn,
    TimeRemainingColumn,
)
from rich.text import Text


class RunProgress(Protocol):
    """What the runner reports: the totals once, then each finished chunk."""

    def start(self, total: int, done: int) -> None: ...
    def advance(self, rows: int) -> None: ...
    def stop(self) -> None: ...


class _Rate(ProgressColumn):
    def render(self, task) -> Text:
        speed = task.finished_speed or task.speed
        return Text(f"{speed:,.1f} variants/s" if speed else "- variants/s")


class RichProgress:
    """A progress bar on a terminal (to `stream`, stderr by default)."""

    def __init__(self, stream: TextIO | None = None):
        self._bar = Progress(
            TextColumn("[bold]variants"),
            BarColumn(),
            MofNCompleteColumn(),
            _Rate(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=Console(file=stream or sys.stderr),
        )
        self._task = None

    def start(self, total: int, done: int) -> None:
        self._bar.start()
        self._task = self._bar.add_task("run", total=total, completed=done)

    def advance(self, rows: int) -> None:
        self._bar.advance(self._task, rows)

    def stop(self) -> None:
        self._bar.stop()


class PlainProgress:
    """One line per finished chunk, for logs and pipes: done/total, variants/s, ETA."""

    def __init__(self, stream: TextIO | None = None):
        self._stream = stream or sys.stderr

    def start(self, total: int, done: int) -> None:
        self._total, self._done, self._t0, self._done0 = total, done, time.perf_counter(), done
        print(
            f"variants {done}/{total} (already written)" if done else f"variants 0/{total}",
            file=self._stream,
            flush=True,
        )

    def advance(self, rows: int) -> None:
        self._done += rows
        elapsed = time.perf_counter() - self._t0
        rate = (self._done - self._done0) / elapsed if elapsed > 0 else float("nan")
        eta = (self._total - self._done) / rate if rate > 0 else float("nan")
        print(
            f"variants {self._done}/{self._total}, {rate:.1f} variants/s, ETA {eta:.0f} s",
            file=self._stream,
            flush=True,
        )

    def stop(self) -> None:
        return None


def for_stream(stream: TextIO | None = None) -> RunProgress:
    """RichProgress when `stream` (stderr by default) is a terminal, else PlainProgress."""
    stream = stream or sys.stderr
    return RichProgress(stream) if stream.isatty() else PlainProgress(stream)
