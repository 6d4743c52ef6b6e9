"""An OS error while a run folder is written (a full disk, a file-size limit, a read-only folder), told in one
message: what failed on which file, what of the run is kept, and the command that finishes it.

Every write of a run goes through results.dataset's atomic writes (a chunk, the manifest, `_search/`,
`_optimise/`, `_report/`), which leave either the whole file or none and name the file in the error;
so after any of them fails, the finished chunks are intact and the command shown completes the work.
"""

from __future__ import annotations

from pathlib import Path

from results import dataset


def message(
    e: OSError, folder: Path, again: str, what: str = "the run", then: str = "finishes the run"
) -> str:
    """The lines to print for `e`, raised while `what` wrote into `folder`; `again` finishes the work.

    Args:
      e: the error (its filename, errno and notes are shown).
      folder: the run folder (or search folder) whose finished chunks are counted.
      again: the command line that finishes the work once the cause is fixed.
      what: what stopped, for the first line ("the run", "the report").
      then: what `again` does.
    """
    why = e.strerror or str(e) or type(e).__name__
    where = f" ({e.filename})" if e.filename else ""
    lines = [f"error: {what} stopped: {why}{where} [{type(e).__name__}, errno {e.errno}]", *kept(folder, e)]
    lines.append(f"  fix that (free space, a file-size limit, permissions), then `{again}` {then}")
    return "\n".join(lines)


def kept(folder: Path, e: BaseException) -> list[str]:
    """The lines after a run stopped: how many finished chunks `folder` keeps, and the notes on `e` (what
    the manifest says)."""
    lines = []
    try:
        n = len(dataset.finished_chunks(folder))
        lines.append(f"  {n} finished chunk{' is' if n == 1 else 's are'} kept in {folder}")
    except Exception:  # noqa: BLE001  (an unreadable folder: the message goes on without the count)
        pass
    return lines + [f"  {note}" for note in getattr(e, "__notes__", [])]
