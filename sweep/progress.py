"""Progress of a run: a rich bar (variants/s, ETA) on a terminal, plain lines otherwise.

Until the first chunk of a session finishes, both show what the run is doing and for how long
("compiling (12 s)"): the first chunk compiles the engine, which can take half a minute without a row.
"""

from __future__ import annotations

import sys
import threading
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

PLAIN_TICK_S = 10.0
"""How often the plain display repeats the phase line (with its elapsed time) while nothing finishes."""


class RunProgress(Protocol):
    """What the runner reports: the totals once, a phase before the first chunk, then each finished chunk."""

    def start(self, total: int, done: int) -> None: ...
    def phase(self, text: str) -> None:
        """What the run is doing until the next chunk finishes (shown with its elapsed time)."""
        ...

    def advance(self, rows: int) -> None: ...
    def note(self, text: str) -> None:
        """A line for the user (e.g. a stale lock taken over)."""
        ...

    def stop(self) -> None: ...


class _Rate(ProgressColumn):
    def render(self, task) -> Text:
        speed = task.finished_speed or task.speed
        return Text(f"{speed:,.1f} variants/s" if speed else "- variants/s")


class _Phase(ProgressColumn):
    """`compiling (12 s)` while a phase is set, else nothing."""

    def render(self, task) -> Text:
        phase, since = task.fields.get("phase"), task.fields.get("since")
        if not phase:
            return Text("")
        return Text(f"{phase} ({time.monotonic() - since:.0f} s)", style="yellow")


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
            _Phase(),
            console=Console(file=stream or sys.stderr),
        )
        self._task = None

    def start(self, total: int, done: int) -> None:
        self._bar.start()
        self._task = self._bar.add_task("run", total=total, completed=done, phase=None, since=None)

    def phase(self, text: str) -> None:
        self._bar.update(self._task, phase=text, since=time.monotonic())

    def advance(self, rows: int) -> None:
        self._bar.update(self._task, advance=rows, phase=None)

    def note(self, text: str) -> None:
        self._bar.console.print(text, markup=False, highlight=False)

    def stop(self) -> None:
        self._bar.stop()


class PlainProgress:
    """One line per finished chunk, for logs and pipes: done/total, variants/s, ETA; and a line every
    PLAIN_TICK_S seconds while a phase (the compile) runs."""

    def __init__(self, stream: TextIO | None = None, tick_s: float = PLAIN_TICK_S):
        self._stream = stream or sys.stderr
        self._tick_s = tick_s
        self._ticker: threading.Thread | None = None
        self._phase_done = threading.Event()

    def _print(self, line: str) -> None:
        print(line, file=self._stream, flush=True)

    def start(self, total: int, done: int) -> None:
        self._total, self._done, self._t0, self._done0 = total, done, time.perf_counter(), done
        self._print(f"variants {done}/{total} (already written)" if done else f"variants 0/{total}")

    def phase(self, text: str) -> None:
        self._end_phase()
        since = time.monotonic()
        self._print(f"variants {self._done}/{self._total}: {text}")
        done = self._phase_done = threading.Event()

        def tick() -> None:
            while not done.wait(self._tick_s):
                self._print(f"variants {self._done}/{self._total}: {text} ({time.monotonic() - since:.0f} s)")

        self._ticker = threading.Thread(target=tick, name="hopsweep-progress", daemon=True)
        self._ticker.start()

    def _end_phase(self) -> None:
        self._phase_done.set()
        if self._ticker is not None:
            self._ticker.join()
            self._ticker = None

    def advance(self, rows: int) -> None:
        self._end_phase()
        self._done += rows
        elapsed = time.perf_counter() - self._t0
        rate = (self._done - self._done0) / elapsed if elapsed > 0 else float("nan")
        eta = (self._total - self._done) / rate if rate > 0 else float("nan")
        self._print(f"variants {self._done}/{self._total}, {rate:.1f} variants/s, ETA {eta:.0f} s")

    def note(self, text: str) -> None:
        self._print(text)

    def stop(self) -> None:
        self._end_phase()


def for_stream(stream: TextIO | None = None) -> RunProgress:
    """RichProgress when `stream` (stderr by default) is a terminal, else PlainProgress."""
    stream = stream or sys.stderr
    return RichProgress(stream) if stream.isatty() else PlainProgress(stream)
