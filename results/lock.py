"""A run folder's lock: one process at a time writes a run folder (`run`, `run --resume`, `--overwrite`,
`optimise`); the others are refused, told who holds it.

Why `fcntl.flock` on `<folder>/_lock.json` and not the `filelock` package or an O_EXCL pid file:
- The kernel drops a flock when its holder dies, however it dies (SIGKILL, OOM killer, power loss of a
  local disk), so a stale lock can never block a folder, and no pid guessing is needed to clear one (an
  O_EXCL pid file needs "is that pid alive, on this host, and still the same process?", and two processes
  clearing the same stale file race each other).
- The lock file itself holds the holder's pid, host, start time and command, for the refusal's message.
  `filelock.UnixFileLock` opens its file with O_TRUNC, so every refused attempt would erase that record (it
  would need a second file and a second race); the little it adds over `fcntl.flock` is Windows support,
  which hopsweep does not have (the engines run on Linux and macOS).
- A holder that exits normally deletes the file while still holding it; a process that opened the old
  file meanwhile finds, once it holds its lock, that the path no longer names the file it locked, and
  tries again on the new one. A file left behind by a killed process is "stale": the next holder takes it
  over and reports the dead holder (`FolderLock.stale`).
- flock works on local file systems and on NFSv4 (Linux maps it to POSIX locks there); a file system that
  has no locks at all makes `acquire` fail with a message saying so.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import shlex
import socket
import sys
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from results.dataset import RunFolderError
from results.layout import LOCK_NAME

"""The lock file in a run folder (a leading '_': `pandas.read_parquet(folder)` skips it)."""


class FolderInUse(RunFolderError):
    """The run folder is locked by another process (`holder`: its pid, host, start time and command)."""

    def __init__(self, folder: Path, holder: dict[str, Any]):
        self.folder, self.holder = folder, holder
        super().__init__(
            f"{folder} is in use by {describe(holder)}; wait for it to finish, stop it, or use another "
            f"--output"
        )


def describe(holder: dict[str, Any]) -> str:
    """`pid 123 on host h since 2026-01-01T10:00:00Z (`hopsweep run x.yaml`)`, from a lock record."""
    if not holder:
        return "another process (it is just starting: no record yet)"
    cmd = holder.get("command")
    return (
        f"pid {holder.get('pid', '?')} on host {holder.get('host', '?')} "
        f"since {holder.get('started_utc', '?')}" + (f" (`{cmd}`)" if cmd else "")
    )


def default_command() -> str:
    """This process's command line, as a shell would show it."""
    return shlex.join([Path(sys.argv[0]).name or "python", *sys.argv[1:]])


@dataclass
class FolderLock:
    """A held lock: release it (or leave the `with` block) when the folder is no longer written."""

    path: Path
    fd: int
    holder: dict[str, Any]
    stale: dict[str, Any] | None = None
    """The record a killed holder left behind, or None."""
    _released: bool = field(default=False, repr=False)

    def release(self) -> None:
        """Delete the lock file while holding it, then let go (idempotent)."""
        if self._released:
            return
        self._released = True
        try:
            self.path.unlink(missing_ok=True)
        except OSError:
            pass  # e.g. a read-only folder: the kernel drops the lock anyway; the file is then stale
        os.close(self.fd)

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _read(fd: int) -> dict[str, Any]:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        text = os.read(fd, 1 << 16).decode("utf-8", "replace")
        record = json.loads(text) if text.strip() else {}
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}


def folder_problem(out: Path) -> str | None:
    """Why a run could not write the folder `out` (a file there, a parent that is a file or read-only)."""
    if out.exists():
        if not out.is_dir():
            return f"output {out} is a file, not a folder: give a folder for the run"
        if not os.access(out, os.W_OK | os.X_OK):
            return f"output {out} is not writable"
        return None
    parent = out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        return f"output {out} cannot be created: {parent} is a file"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"output {out} cannot be created: {parent} is not writable"
    return None


def make_folder(folder: Path) -> None:
    """Create the run folder (and its parents), or say in a RunFolderError why it cannot be."""
    problem = folder_problem(folder)
    if problem:
        raise RunFolderError(problem)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise RunFolderError(f"output {folder} cannot be created: {e.strerror or e}") from None


def acquire(folder: str | Path, command: str | None = None) -> FolderLock:
    """Lock `folder` (created if need be) for this process, or refuse.

    Args:
      folder: the run folder.
      command: what this process is doing, for a refused process's message (default: its argv).

    Returns:
      The held FolderLock (its `stale` holds the record of a dead holder whose lock it took over).

    Raises:
      FolderInUse: another live process holds the folder.
      RunFolderError: the folder cannot be created, or locked on this file system.
    """
    folder = Path(folder)
    make_folder(folder)
    path = folder / LOCK_NAME
    patience = 10  # an empty record: a holder between its flock and its write, or `check` looking
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        except OSError as e:
            raise RunFolderError(f"cannot create the lock {path}: {e.strerror or e}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read(fd)
            os.close(fd)
            if not holder and patience > 0:
                patience -= 1
                time.sleep(0.05)
                continue
            raise FolderInUse(folder, holder) from None
        except OSError as e:
            os.close(fd)
            if e.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
                raise RunFolderError(
                    f"cannot lock {path}: this file system has no file locks ({e.strerror}); "
                    f"put the run folder on a local disk"
                ) from None
            raise
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # the holder deleted the file between our open and flock: lock the new one
    stale = _read(fd) or None
    holder = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started_utc": datetime.now(UTC).isoformat(timespec="seconds").replace("+00:00", "Z"),
        "command": command or default_command(),
    }
    try:
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, (json.dumps(holder) + "\n").encode())
    except OSError:
        pass  # a full disk: the lock holds all the same; a refused process then names no holder
    return FolderLock(path, fd, holder, stale)


def holder(folder: str | Path) -> dict[str, Any] | None:
    """The record of the process holding `folder`'s lock, or None when no live process holds it."""
    path = Path(folder) / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return _read(fd)
    except OSError:
        return None
    finally:
        os.close(fd)
    return None
