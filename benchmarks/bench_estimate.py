"""`hopsweep check`'s run-time estimate against measured `hopsweep run`s of the shipped configs, per engine.

    python benchmarks/bench_estimate.py                                  # every config x engine (~15 min)
    python benchmarks/bench_estimate.py --configs configs/pitch-problem.yaml --engines thesis

For each config and each engine that runs its mode (the thesis engine is vertical only) the config is
loaded with `engine` replaced, its output sent to a temporary folder and, above --max-variants, its
grid cut (the axis with the most points loses points until the grid fits; samples are cut the same way)
while the chunk size is kept, so the engine sees the shipped batch. The estimate is the one `check`
prints (sweep.estimate.for_config) of exactly the config that runs. Each run is a child `hopsweep run`
timed by its wall: first with an empty compile cache (a fresh HOPSWEEP_CACHE_DIR), then, for engines
that compile, again on the cache it filled (`--overwrite`). A ratio is estimate / measured; the target
is |ratio - 1| <= 0.25. The load average is printed with every row (the machine is shared).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from sweep import config, estimate

ROOT = Path(__file__).resolve().parent.parent
HOPSWEEP = [sys.executable, "-c", "from sweep.cli import main; main()"]
"""The CLI in a child process (as the `hopsweep` script runs it)."""
TARGET = 0.25
"""|estimate / measured - 1| the issue asks for."""


def _axis_len(v) -> int:
    """Points of one grid axis of a design / controller section (1 for a constant or a draw)."""
    if isinstance(v, list):
        return len(v)
    if isinstance(v, dict) and "values" in v:
        return len(v["values"])
    if isinstance(v, dict) and ({"linspace", "logspace"} & v.keys()):
        return int(v.get("linspace", v.get("logspace"))[2])
    return 1


def _cut_axis(v, n: int):
    """The same axis with n points: the first n values, or the same range in n points."""
    if isinstance(v, list):
        return v[:n]
    if "values" in v:
        return {**v, "values": v["values"][:n]}
    key = "linspace" if "linspace" in v else "logspace"
    lo, hi, _ = v[key]
    return {**v, key: [lo, hi, n]}


def shrink(raw: dict, max_variants: int) -> dict:
    """`raw` (a config's YAML mapping) with its grid and samples cut to at most max_variants variants."""
    out = {**raw, "design": dict(raw.get("design", {})), "controller": dict(raw.get("controller", {}))}
    axes = [
        (section, key)
        for section in ("design", "controller")
        for key, v in out[section].items()
        if _axis_len(v) > 1 and key != "target_velocity_m_per_s"
    ]

    def size() -> int:
        n = out.get("samples", 1)
        for section, key in axes:
            n *= _axis_len(out[section][key])
        return n

    while size() > max_variants:
        lens = {ax: _axis_len(out[ax[0]][ax[1]]) for ax in axes}
        if out.get("samples", 1) >= max(lens.values(), default=1):
            out["samples"] = max(1, out["samples"] * max_variants // size())
            continue
        section, key = max(lens, key=lens.get)
        out[section][key] = _cut_axis(out[section][key], lens[(section, key)] - 1)
    return out


def _run(cfg_path: Path, cache: str, overwrite: bool) -> float:
    """Wall seconds of a child `hopsweep run` on the compile cache `cache`."""
    env = {**os.environ, "HOPSWEEP_CACHE_DIR": cache, "PYTHONPATH": str(ROOT)}
    cmd = [*HOPSWEEP, "run", str(cfg_path), *(["--overwrite"] if overwrite else [])]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({out.returncode}):\n{out.stderr[-3000:]}")
    return wall


def row(path: Path, engine: str, max_variants: int, tmp: Path) -> dict | None:
    """One config x engine: estimate and measured walls (None when the engine does not run its mode)."""
    raw = shrink({**yaml.safe_load(path.read_text()), "engine": engine}, max_variants)
    if engine not in config.ENGINE_NAMES or not estimate.ENGINES[engine].runs(raw.get("mode", "vertical")):
        return None
    raw["output"] = str(tmp / f"{path.stem}-{engine}")
    cfg_path = tmp / f"{path.stem}-{engine}.yaml"
    cfg_path.write_text(yaml.safe_dump(raw, sort_keys=False))
    sp, est = estimate.for_config(config.load(cfg_path))
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as cache:
        cold = _run(cfg_path, cache, overwrite=False)
        warm = (
            _run(cfg_path, cache, overwrite=True)
            if max(estimate.ENGINES[engine].compile_s.values())
            else None
        )
    out = {
        "config": path.stem,
        "engine": engine,
        "variants": sp.n_variants,
        "est_cold_s": est.run_s,
        "cold_s": cold,
        "est_warm_s": est.run_cached_s,
        "warm_s": warm,
        "load": f"{load:.1f}-{os.getloadavg()[0]:.1f}",
    }
    print(_line(out), flush=True)
    return out


def _ratio(est: float, measured: float | None) -> str:
    """`estimate / measured` with a mark where it misses the target."""
    if measured is None:
        return "-"
    r = est / measured
    return f"{r:.2f}" + ("" if abs(r - 1) <= TARGET else " (miss)")


def _s(x: float) -> str:
    """Seconds to two significant digits (at least whole seconds)."""
    return f"{x:.1f}" if x < 10 else f"{x:.0f}"


def _line(r: dict) -> str:
    """One markdown table row."""
    warm = "-" if r["warm_s"] is None else f"{_s(r['est_warm_s'])} / {_s(r['warm_s'])}"
    return (
        f"| {r['config']} | {r['engine']} | {r['variants']} | {_s(r['est_cold_s'])} / {_s(r['cold_s'])} | "
        f"{_ratio(r['est_cold_s'], r['cold_s'])} | {warm} | {_ratio(r['est_warm_s'], r['warm_s'])} | "
        f"{r['load']} |"
    )


HEADER = (
    "| config | engine | variants | empty cache: estimate / measured s | ratio | full cache: estimate / "
    "measured s | ratio | load |\n| --- | --- | --- | --- | --- | --- | --- | --- |"
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--configs", nargs="+", type=Path, default=sorted((ROOT / "configs").glob("*.yaml")))
    ap.add_argument("--engines", nargs="+", default=list(estimate.ENGINES), choices=list(estimate.ENGINES))
    ap.add_argument("--max-variants", type=int, default=2000, help="cut bigger grids to this (default 2000)")
    args = ap.parse_args()
    print(f"# {time.strftime('%Y-%m-%d %H:%M')} UTC, load {os.getloadavg()}, {os.cpu_count()} cores")
    print(HEADER, flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for path in args.configs:
            for engine in args.engines:
                r = row(path, engine, args.max_variants, Path(tmp))
                rows.extend([r] if r else [])
    ratios = {e: [] for e in args.engines}
    for r in rows:
        ratios[r["engine"]] += [r["est_cold_s"] / r["cold_s"]]
        ratios[r["engine"]] += [r["est_warm_s"] / r["warm_s"]] if r["warm_s"] else []
    every = [x for xs in ratios.values() for x in xs]
    per_engine = ", ".join(
        f"{e} {sum(abs(x - 1) <= TARGET for x in xs)} of {len(xs)} ({min(xs):.2f}-{max(xs):.2f})"
        for e, xs in ratios.items()
        if xs
    )
    hits = sum(abs(x - 1) <= TARGET for x in every)
    print(f"# within {TARGET:.0%}: {hits} of {len(every)} ratios ({per_engine}); load now {os.getloadavg()}")
    print("\n".join([HEADER, *map(_line, rows)]))


if __name__ == "__main__":
    main()
