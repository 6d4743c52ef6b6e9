"""The names of a run folder's files and folders, in one place (results.dataset describes the layout).

    <run>/_manifest.json                 provenance and per-chunk status
    <run>/_lock.json                     the lock of the process writing the folder
    <run>/data/chunk-00000.parquet       the rows, one file per chunk
    <run>/_scenarios/chunk-00000.parquet each design under every scenario (a run with `scenarios:`)
    <run>/_search/{feasible,pareto,best}.parquet   the end of `hopsweep run`
    <run>/_search/step_check.parquet     its designs re-simulated at half their step (results.step_check)
    <run>/_optimise/                     `hopsweep optimise`: a run folder of its own, and
                                         history.parquet, designs.parquet, optimise.json
    <run>/_report/                       `hopsweep report`

A leading '_' or '.' keeps a name out of `pandas.read_parquet(<run>)`, which then reads only the rows.
"""

from __future__ import annotations

import re

MANIFEST_NAME = "_manifest.json"
LOCK_NAME = "_lock.json"
DATA_DIR = "data"
SCENARIO_DIR = "_scenarios"
SEARCH_DIR = "_search"
OPTIMISE_DIR = "_optimise"
REPORT_DIR = "_report"
OPTIMISE_JSON = "optimise.json"
"""The search's record in `_optimise/` (config, engines, variant counts, timings)."""
CHUNK_GLOB = "chunk-*.parquet"
CHUNK_RE = re.compile(r"^chunk-(\d{5,})\.parquet$")


def chunk_name(index: int) -> str:
    """The file name of chunk `index` (under data/, and under _scenarios/ for its scenario rows)."""
    return f"chunk-{index:05d}.parquet"


def table_name(name: str) -> str:
    """The file name of a named table beside the rows (`best` -> best.parquet)."""
    return f"{name}.parquet"
