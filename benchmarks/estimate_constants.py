"""Measure the constants of `hopsweep check`'s rough estimates, per engine, and print them ready to paste.

    python benchmarks/estimate_constants.py --engine mjx native thesis     # every engine (~30 min)
    python benchmarks/estimate_constants.py --engine thesis --steps 2000   # one engine, shorter calls
    python benchmarks/estimate_constants.py --engine mjx --cases 3d:ideal 3d:dc_motor   # some cases
    python benchmarks/estimate_constants.py --engine mjx thesis --controllers 128 --calls 2   # controllers

Per engine, each case in its own process (a fresh XLA process) with an empty compile cache (a temporary
HOPSWEEP_CACHE_DIR): the thesis robot (CARE33H) with body mass 3-8 kg, spring 2000-6000 N/m and lead
5-20 mm mixed over the batch (a step's cost depends on the hopping: the solver iterates on contacts and
stops), ramp control (raibert in 3D, from 1 degree), 0.5 ms. Per case (mode x actuator model), each batch
of --batches in its own process: the time per variant-step of the fastest compiled call (--calls per
case; sweep.estimate joins the batches' points), and the compile (first call minus the
fastest later one) with the cache empty; in one more process per case on the same cache (its middle
batch), the compile with the cache full (its first call's compile counter: the load);
model building per call; and the start-up and end-of-run overhead of a `hopsweep run` (its wall minus the
chunks' wall, from the manifest) of a 2-variant config. The output is the `ENGINES` entries of
sweep/estimate.py, with the date, the batches and the load average: paste them over the old ones.
With --controllers, each controller kind against the one the constants were measured with, instead: its
compile, load and time per variant-step as multiples, the `controllers` entry of the engine.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mjx_model.controller import kinds_for
from mjx_model.draws import THESIS_ROBOT
from sweep.estimate import CONSTANTS_KIND

ROOT = Path(__file__).resolve().parent.parent
HOPSWEEP = [sys.executable, "-c", "from sweep.cli import main; main()"]
"""The CLI in a child process (as the `hopsweep` script runs it)."""
MODES = {"mjx": ("vertical", "3d"), "native": ("vertical", "3d"), "thesis": ("vertical",)}
"""The modes each engine runs (the thesis engine's models are vertical only)."""
CASES = {e: [f"{mode}:{a}" for mode in modes for a in ("ideal", "dc_motor")] for e, modes in MODES.items()}
"""Each engine's cases, mode:actuator_model."""
STEPS_3D = 2000
"""3D steps per call by default: 1 s from a 1-degree release, about 40 s per call at batch 4096."""
COMPILES = ("mjx", "thesis")
"""The engines that compile (native is MuJoCo C: its first call's extra second is not cached, not counted)."""
STEPS = {"mjx": 3000, "native": 2000, "thesis": 6000}
"""Steps per call by default: 1-3 s of hopping (a first drop alone is mostly flight, and a step in stance
costs more: the solver iterates on the contact), about 10-30 s per call at batch 1024."""


def _one(engine: str, batch: int, steps: int, calls: int, cases: list[str]) -> list[dict]:
    """Each case ("mode:actuator_model", or "mode:actuator_model:kind" for another controller than the
    mode's CONSTANTS_KIND) called `calls` times on one batch in this process, interleaved
    (case A, case B, A, B, ...: a change of load hits both): per case the first call's wall, and the
    wall and the engine's own timings of its fastest later call (the least disturbed), and the first call's
    compile counter (tracing, lowering and XLA's compile, or the cache's load)."""
    from mjx_model import runtime

    runtime.configure()
    from mjx_model.contract import EngineOptions
    from mjx_model.controller import Controller
    from mjx_model.engines import get_engine
    from mjx_model.params import Design

    simulate = get_engine(engine)
    runs = []
    for case in cases:
        mode, actuator, *kind = case.split(":")
        extra = {"initial_tilt_deg": 1.0} if mode == "3d" else {}
        base = Design.from_catalogue("CARE33H", **THESIS_ROBOT, **extra)
        cols = {k: np.full(batch, v) for k, v in base.columns().items()}
        cols["spring_k_n_per_m"] = np.resize(np.linspace(2000.0, 6000.0, 5), batch)
        cols["body_mass_kg"] = np.resize(np.linspace(3.0, 8.0, 4), batch)
        cols["lead_m"] = np.resize([0.005, 0.01, 0.02], batch)
        opts = EngineOptions(mode=mode, duration_s=steps * 0.0005, timestep_s=0.0005, actuator_model=actuator)
        runs.append(
            (Design.from_columns(cols, batch), Controller(kind[0] if kind else CONSTANTS_KIND[mode]), opts)
        )
    walls, timings = [[] for _ in cases], [[] for _ in cases]
    for _ in range(calls):
        for i, args in enumerate(runs):
            t0 = time.perf_counter()
            res = simulate(*args)
            walls[i].append(time.perf_counter() - t0)
            timings[i].append(res.timings_s)
    out = []
    for w, t in zip(walls, timings, strict=True):
        best = min(range(1, calls), key=lambda i: w[i])
        first = {"first_s": w[0], "first_compile_s": t[0]["compile_s"]}
        out.append({**first, "second_s": w[best], "second": t[best]})
    out[-1]["peak_rss_b"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return out


def _child(cache: str, *args) -> dict:
    """_one in a fresh process with HOPSWEEP_CACHE_DIR=cache."""
    env = {**os.environ, "HOPSWEEP_CACHE_DIR": cache, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, __file__, "--one", *map(str, args)]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{out.stderr[-3000:]}")
    got = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"# {args}: {got}", file=sys.stderr)
    return got


def _overhead(engine: str, cache: str) -> float:
    """Wall of a 2-variant `hopsweep run` minus its chunks' and its step check's walls: start-up, config,
    manifest, summary (with constraints and two objectives, as the shipped configs have: the summary writes
    the Pareto front). The step check is counted apart, as the engine calls it makes (sweep.estimate)."""
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "tiny.yaml"
        cfg.write_text(
            f"name: tiny\nengine: {engine}\nduration_s: 0.05\nchunk_size: 2\noutput: {tmp}/run\n"
            "design:\n  spring_k_n_per_m: {values: [3000, 4000]}\ncontroller:\n  kind: ramp\n"
            "constraints:\n  stance_time_s: {min: 0.1}\n  energy_margin_j: {min: 0.0}\n"
            "objectives:\n  - minimise: total_mass_kg\n  - maximise: energy_margin_j\n"
        )
        env = {**os.environ, "HOPSWEEP_CACHE_DIR": cache, "PYTHONPATH": str(ROOT)}
        t0 = time.perf_counter()
        out = subprocess.run([*HOPSWEEP, "run", str(cfg)], capture_output=True, text=True, env=env)
        wall = time.perf_counter() - t0
        if out.returncode != 0:
            raise RuntimeError(f"hopsweep run failed:\n{out.stderr[-3000:]}")
        manifest = json.loads((Path(tmp) / "run" / "_manifest.json").read_text())
        check_s = manifest.get("step_check", {}).get("wall_s", 0.0)
        return wall - sum(c["wall_s"] for c in manifest["chunks"].values()) - check_s


def fit(x: list[float], y: list[float]) -> tuple[float, float]:
    """(a, b) >= 0 of y = a + b x, least squares in relative error (each point weighted by 1 / its value; a
    coefficient that would be negative is 0 and the other refitted)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    w = 1.0 / np.maximum(np.abs(y), 1e-12)
    cols = np.stack([np.ones_like(x), x], axis=1) * w[:, None]
    (a, b), *_ = np.linalg.lstsq(cols, y * w, rcond=None)
    if a < 0 or b < 0:  # one term alone: each fitted, the better kept
        alone = [np.linalg.lstsq(cols[:, [i]], y * w, rcond=None) for i in (0, 1)]
        i = int(np.argmin([float(r[1][0]) if len(r[1]) else np.inf for r in alone]))
        a, b = (float(alone[0][0][0]), 0.0) if i == 0 else (0.0, float(alone[1][0][0]))
    return max(float(a), 0.0), max(float(b), 0.0)


def measure(engine: str, batches: list[int], steps: dict[str, int], calls: int, cases: list[str]) -> dict:
    """The constants of one engine's `cases` (see the module docstring), each case at each batch in its own
    process, then each case's warm compile at the middle batch on the cache they filled; model building
    with vertical:ideal, and the overhead always."""
    mid = batches[len(batches) // 2]
    out: dict = {"batches": batches, "cases": {}}
    with tempfile.TemporaryDirectory() as cache:  # every (case, batch) is its own compiled shape: cold
        for case in cases:
            n = steps[case.split(":")[0]]
            rows = [_child(cache, engine, b, n, calls, case)[0] for b in batches]
            s_per_vs = [r["second"]["run_s"] / (b * n) for r, b in zip(rows, batches, strict=True)]
            compile_cold = [r["first_s"] - r["second_s"] for r in rows]
            out["cases"][case] = {
                "steps": n,
                "s_per_variant_step": s_per_vs,
                "compile_s": float(np.median(compile_cold)) if engine in COMPILES else 0.0,
                "compile_cold_each_s": compile_cold,
            }
            if case == "vertical:ideal":
                builds = [r["second"]["build_s"] for r in rows]
                out["build_s"] = builds
                out["build_fit"] = fit(batches, builds) if max(builds) > 1e-3 else (0.0, 0.0)
        for case in cases:  # each case's `mid` shape is in the cache now
            (warm,) = _child(cache, engine, mid, steps[case.split(":")[0]], 2, case)  # the first call's load
            out["cases"][case]["compile_warm_s"] = warm["first_compile_s"]  # a difference of walls is noisier
    with tempfile.TemporaryDirectory() as cache:
        _overhead(engine, cache)  # fills the cache: the overhead is then start-up alone
        out["overhead_s"] = _overhead(engine, cache)
    return out


def measure_controllers(engine: str, batch: int, steps: dict[str, int], calls: int) -> dict:
    """Each controller kind's (compile, load, time per variant-step) against the mode's CONSTANTS_KIND, per
    mode, DC motor, one batch: each kind in its own process on an empty cache, then twice again on the cache
    it filled (the faster first call's compile counter: the load, about a second, varies by a third)."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        for mode in MODES[engine]:
            got = {}
            for kind in kinds_for(mode):
                case = f"{mode}:dc_motor:{kind}"
                (cold,) = _child(cache, engine, batch, steps[mode], calls, case)
                loads = [_child(cache, engine, batch, steps[mode], 2, case)[0] for _ in range(2)]
                warm = min(r["first_compile_s"] for r in loads)
                got[kind] = (cold["first_s"] - cold["second_s"], warm, cold["second"]["run_s"])
            base = got[CONSTANTS_KIND[mode]]
            for kind, values in got.items():
                if kind != CONSTANTS_KIND[mode]:
                    ratios = [v / b if b > 0 else 1.0 for v, b in zip(values, base, strict=True)]
                    out[f"{mode}:{kind}"] = {"raw": values, "base": base, "x": ratios}
    return out


def paste_controllers(m: dict, compiles: bool) -> str:
    """The `controllers` entry of an EngineConstants, every kind measured: keep those that a second run puts
    off by the same side (sweep.estimate). An engine that compiles nothing gets the first call's extra
    seconds over the base kind's instead of compile and load multiples."""
    items = []
    for key, c in m.items():
        cx, lx, sx = c["x"]
        extra = max(c["raw"][0] - c["base"][0], 0.0)
        args = f"compile_x={cx:.2f}, load_x={lx:.2f}" if compiles else f"first_call_s={extra:.1f}"
        items.append(f'            "{key}": ControllerCost({args}, step_x={sx:.2f}),')
    return "\n".join(["        controllers={", *items, "        },"])


def _g(x: float) -> str:
    """x to 3 significant digits as a float literal."""
    return repr(float(f"{x:.3g}"))


def paste(engine: str, m: dict) -> str:
    """The EngineConstants entry of sweep/estimate.py for one engine."""
    load = os.getloadavg()[0]
    compiles = engine in COMPILES
    lines = [f"    # {datetime.date.today()}, load {load:.1f}, at 0.5 ms, compile (s) per case:"]
    for case, c in m["cases"].items():
        comp = ", ".join(f"{x:.1f}" for x in c["compile_cold_each_s"])
        warm = f"; {c['compile_warm_s']:.1f} s from a full cache" if compiles else ""
        lines.append(f"    # {case} ({c['steps']} steps): compile {comp}{warm}")
    builds = ", ".join(f"{c:.2f}" for c in m.get("build_s", []))
    lines.append(f"    # build {builds or '(not measured)'} s")

    def points(c: dict) -> str:
        """One case's (batch, seconds per variant-step) points as a tuple literal's items."""
        pairs = zip(m["batches"], c["s_per_variant_step"], strict=True)
        return ", ".join(f"({b}, {_g(x)})" for b, x in pairs)

    rates = ", ".join(f'"{k}": ({points(c)})' for k, c in m["cases"].items())
    fitted = m.get("build_fit")
    build = [f"        build_s=({_g(fitted[0])}, {_g(fitted[1])}),"] if fitted else []
    comps = ", ".join(f'"{k}": {c["compile_s"]:.1f}' for k, c in m["cases"].items())
    warms = ", ".join(f'"{k}": {c["compile_warm_s"] if compiles else 0.0:.1f}' for k, c in m["cases"].items())
    lines += [
        f'    "{engine}": EngineConstants(',
        f"        s_per_variant_step={{{rates}}},",
        f"        compile_s={{{comps}}},",
        f"        compile_warm_s={{{warms}}},",
        *build,
        f"        overhead_s={m['overhead_s']:.1f},",
        "    ),",
    ]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--engine", nargs="+", default=["mjx", "native", "thesis"], choices=list(MODES))
    ap.add_argument("--batches", nargs="+", type=int, default=[16, 128, 1024, 4096])
    ap.add_argument(
        "--steps", type=int, help="vertical steps per call at 0.5 ms (default: STEPS, per engine)"
    )
    ap.add_argument("--steps-3d", type=int, default=STEPS_3D, help="3D steps per call at 0.5 ms")
    ap.add_argument("--calls", type=int, default=3, help="calls per case: the fastest after the first")
    ap.add_argument(
        "--cases", nargs="+", metavar="MODE:ACTUATOR", help="only these cases (default: all of the engine's)"
    )
    ap.add_argument(
        "--controllers",
        type=int,
        metavar="BATCH",
        help="instead: each controller kind's factors against the mode's own, DC motor, at this batch",
    )
    args = ap.parse_args()
    for engine in args.engine:
        t0, load0 = time.perf_counter(), os.getloadavg()[0]
        steps = {"vertical": args.steps or STEPS[engine], "3d": args.steps_3d}
        if args.controllers:
            m = measure_controllers(engine, args.controllers, steps, args.calls)
            print(
                f"# {engine}: {time.perf_counter() - t0:.0f} s, load {load0:.1f} -> {os.getloadavg()[0]:.1f}"
            )
            print(f"# raw: {json.dumps(m)}")
            print(f"    # {engine}, {datetime.date.today()}, batch {args.controllers}:")
            print(paste_controllers(m, engine in COMPILES), flush=True)
            continue
        cases = [c for c in CASES[engine] if args.cases is None or c in args.cases]
        m = measure(engine, args.batches, steps, args.calls, cases)
        print(f"# {engine}: {time.perf_counter() - t0:.0f} s, load {load0:.1f} -> {os.getloadavg()[0]:.1f}")
        print(f"# raw: {json.dumps(m)}")
        print(paste(engine, m), flush=True)


if __name__ == "__main__":
    if sys.argv[1:2] == ["--one"]:
        e, b, s, n, *cases = sys.argv[2:]
        print(json.dumps(_one(e, int(b), int(s), int(n), cases)))
    else:
        main()
