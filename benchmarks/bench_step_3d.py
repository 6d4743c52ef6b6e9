"""How often a 3D verdict depends on the step: the measurement behind `timestep_s: auto`'s rule in 3D.

A seeded random sample of raibert designs (the thesis robot on CARE33H with lead, release tilt, leg damping,
base radius and spring drawn uniformly), hopping in place, is run on --engine (MJX, or native MuJoCo:
the two agree in 3D to 1e-9 s in stance, tests/test_raibert.py) at each step of --steps and at the
--reference step, on each actuator model. Against the reference, a design's verdict
**flips** when its status changes or its hop count moves by more than 1, and it has **moved** when its
verdict holds but a key metric moves past the step check's tolerance (results.step_check.column_tolerance,
with the tolerance the step check gives a row run at that step). The issue's step-dependent design (the
thesis robot on a 20 mm lead, 5 N s/m of leg damping, released at 5 degrees) runs beside the sample and
is reported apart, never counted in the sample's rates.

Run: `python benchmarks/bench_step_3d.py` (63 designs, 8 s, MJX, steps 1, 0.5 and 0.25 ms against
0.125 ms, both actuator models: about 45 minutes per actuator model on 2 busy cores, of which four
compiles of 2-5 minutes; each step's run is cached under --cache, so an interrupted measurement resumes,
and a second call with other --steps or --reference reuses the runs it shares).
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd

from mjx_model import mjcf, runtime, timestep
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.draws import THESIS_ROBOT
from mjx_model.engines import get_engine
from mjx_model.params import Design
from results import step_check as rsc
from results import table

RANGES = {
    "lead_m": (0.010, 0.030),
    "initial_tilt_deg": (0.0, 5.0),
    "leg_damping_n_s_per_m": (0.0, 10.0),
    "base_radius_m": (0.08, 0.25),
    "spring_k_n_per_m": (2500.0, 5000.0),
}
"""The sample's ranges (those of the issue's measurement of 48 designs)."""
ISSUE_DESIGN = dict(lead_m=0.02, leg_damping_n_s_per_m=5.0, initial_tilt_deg=5.0)
KEY_METRICS = [
    "max_tilt_deg",
    "drift_m",
    "stance_time_s",
    "flight_time_s",
    "apex_last_m",
    "actuator_work_per_stance_j",
    "energy_margin_j",
    "electrical_energy_per_hop_j",
    "peak_motor_current_a",
]
"""The metrics compared where a design hops at both steps (the 3D configs' constraints and the pitch
problem's energies; the motor's columns are NaN under the ideal servo and then skipped)."""


def sample(n: int, seed: int) -> Design:
    """n random designs, then the issue's design as row n."""
    rng = np.random.default_rng(seed)
    drawn = {k: rng.uniform(lo, hi, n) for k, (lo, hi) in RANGES.items()}
    rows = [
        Design.from_catalogue("CARE33H", **{**THESIS_ROBOT, **{k: float(v[i]) for k, v in drawn.items()}})
        for i in range(n)
    ]
    rows.append(Design.from_catalogue("CARE33H", **{**THESIS_ROBOT, **ISSUE_DESIGN}))
    return Design.stack(rows)


def run(
    designs: Design, engine: str, actuator_model: str, dt: float, duration_s: float, cache: Path
) -> pd.DataFrame:
    """The designs' rows at step dt (raibert in place), from the cache when there."""
    path = cache / f"{engine}_{actuator_model}_{dt * 1e6:.1f}us.parquet"
    if path.exists():
        return pd.read_parquet(path)
    options = EngineOptions("3d", duration_s, dt, actuator_model=actuator_model)
    t0 = time.perf_counter()
    res = get_engine(engine)(designs, Controller("raibert"), options)
    wall = time.perf_counter() - t0
    actuator = np.array(["CARE33H"] * len(designs), dtype=object)
    rows = table.chunk_table(0, 0, designs, actuator, res, [], dt).to_pandas()
    rows["wall_s"] = wall
    rows["compile_s"] = float(res.timings_s.get("compile_s", 0.0))
    cache.mkdir(parents=True, exist_ok=True)
    rows.to_parquet(path)
    print(
        f"  {engine} {actuator_model} {dt * 1e3:g} ms: {wall:.0f} s ({rows.compile_s.iloc[0]:.0f} s compile)",
        flush=True,
    )
    return rows


def judge(rows: pd.DataFrame, ref: pd.DataFrame, dt: float) -> pd.DataFrame:
    """Per design: verdict_flipped and step_converged of `rows` (at dt) against `ref`, with the
    tolerances the step check gives a row run at dt (its half step is the fine step)."""
    fine = ref.copy()
    fine["timestep_s"] = 0.5 * dt
    columns = [c for c in KEY_METRICS if np.isfinite(rows[c]).any() or np.isfinite(ref[c]).any()]
    out = rsc.compare(rows, fine, columns)
    moved = []
    for i in range(len(rows)):
        far = []
        if rows["status"].iloc[i] == rsc.OK and ref["status"].iloc[i] == rsc.OK:
            for c in columns:
                a, b = rows[c].iloc[i], ref[c].iloc[i]
                tol = rsc.column_tolerance(c, rows[c].iloc[[i]], rows.iloc[[i]], np.array([0.5 * dt]))[0]
                if not (np.isnan(a) and np.isnan(b)) and not abs(a - b) <= tol:
                    far.append(c)
        moved.append(far)
    out["moved"] = moved
    return out


def why(rows: pd.DataFrame, ref: pd.DataFrame, i: int) -> str:
    """A flipped or moved design in one line: its fields, and its verdict at both steps."""
    r, f = rows.iloc[i], ref.iloc[i]
    fields = (
        f"lead {r.lead_m * 1e3:.1f} mm, tilt {r.initial_tilt_deg:.2f} deg, damping "
        f"{r.leg_damping_n_s_per_m:.1f} N s/m, R {r.base_radius_m:.3f} m, k {r.spring_k_n_per_m:.0f} N/m"
    )
    return (
        f"{fields}: {r.status} {r.n_hops} hops (tilt {r.max_tilt_deg:.2f} deg) against "
        f"{f.status} {f.n_hops} (tilt {f.max_tilt_deg:.2f} deg)"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--designs", type=int, default=63)
    p.add_argument("--engine", choices=["mjx", "native"], default="mjx")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration-s", type=float, default=8.0)
    p.add_argument("--steps", type=float, nargs="+", default=[0.001, 0.0005, 0.00025])
    p.add_argument("--reference", type=float, default=0.000125)
    p.add_argument("--actuator-model", nargs="+", default=["dc_motor", "ideal"])
    p.add_argument("--cache", type=Path, default=Path("/tmp/bench_step_3d"))
    p.add_argument("--verbose", action="store_true", help="also list every design that moved a metric")
    args = p.parse_args()
    runtime.configure()
    designs = sample(args.designs, args.seed)
    n = args.designs
    print(f"{n} designs (seed {args.seed}) and the issue's design, {args.duration_s:g} s, {args.engine}")
    ratio = mjcf.timestep_ratio(designs, 0.0005)
    print(
        f"stiffest-mode ratio at 0.5 ms: {ratio.min():.3f}-{ratio.max():.3f}; vertical-mode ladder steps "
        f"(us): {sorted(set((timestep.ladder_timesteps_s(designs, 0.0005) * 1e6).round(2)))}"
    )
    for am in args.actuator_model:
        cache = args.cache / f"seed{args.seed}_n{n}_{args.duration_s:g}s"
        results = {
            dt: run(designs, args.engine, am, dt, args.duration_s, cache)
            for dt in [*args.steps, args.reference]
        }
        ref = results[args.reference]
        n_ok = int((ref.status[:n] == rsc.OK).sum())
        print(f"\n{am}: reference {args.reference * 1e3:g} ms: {n_ok} of {n} ok")
        print("| step | run (s) | verdict flipped | a key metric moved | moved, per metric | issue design |")
        print("| --- | --- | --- | --- | --- | --- |")
        for dt in [*args.steps, args.reference]:
            rows = results[dt]
            j = judge(rows, ref, dt)
            flipped = np.flatnonzero(j["verdict_flipped"].to_numpy()[:n])
            moved = np.flatnonzero((~j["step_converged"] & ~j["verdict_flipped"]).to_numpy()[:n])
            per = Counter(c for i in moved for c in j["moved"].iloc[i])
            issue = rows.iloc[n]
            run_s = rows.wall_s.iloc[0] - rows.compile_s.iloc[0]
            print(
                f"| {dt * 1e3:g} ms | {run_s:.0f} | {len(flipped)} of {n} | {len(moved)} | "
                + (", ".join(f"{c} {k}" for c, k in per.most_common()) or "none")
                + f" | {issue.status} {issue.n_hops} hops (tilt {issue.max_tilt_deg:.1f} deg) |"
            )
            for i in flipped:
                print(f"    flipped {i}: {why(rows, ref, i)}")
            if args.verbose:
                for i in moved:
                    print(f"    moved {i} ({', '.join(j['moved'].iloc[i])}): {why(rows, ref, i)}")


if __name__ == "__main__":
    main()
