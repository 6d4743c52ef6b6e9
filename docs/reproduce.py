"""Re-run the findings on the docs pages and fail when a number moved beyond its stated tolerance.

    python docs/reproduce.py                # the pitch problem: the grid run and the optimiser (~1 min)
    python docs/reproduce.py --3d           # also the 3D sweeps and the 3D page's recipes (~15 min)
    python docs/reproduce.py --3d-search    # also the 3D lightest-under-tilt search (~10 min)
    python docs/reproduce.py --keep DIR     # keep the run folders in DIR (default: a temporary folder)

Every expected number is written once, in EXPECTED below, with its tolerance and why it is that size.
Each also names the page that states it and the text the page shows, and the script checks that the
page still shows it, so a page and this script cannot part silently. Not part of the test suite: it
runs the shipped configs whole. Exit status: 0 every number holds, 1 a number moved beyond its
tolerance, 2 a page no longer shows a number's text.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
PITCH = "findings/pitch-problem.md"
HOP3D = "findings/3d-hopping.md"
# Discrete results (counts of designs) are exact: a count that changes is a changed finding.
EXACT = "a count of designs: any change is a changed finding"
# A simulated metric printed to 3 decimals: half the last printed digit. The engines are float64 and
# deterministic for a given XLA device split; another split moves metrics by 1e-12 relative
# (docs/model/engines.md).
PRINTED = "half the last digit the page prints (float64 round-off is 1e-12 relative)"
# The optimiser's answer is the end of 60 smoothed-gradient steps from 8 starts; round-off from another
# device split can move the iterates. 1% is finer than any conclusion drawn from it (lead 11-20 mm).
SEARCH = "1%: the end point of an iterative search, stated to 3-4 significant figures"


@dataclass(frozen=True)
class Expected:
    """One number on a page: what measures it, its value and tolerance, and the text the page shows."""

    name: str
    run: str  # the key of RUNS that produces it
    measure: Callable[[dict[str, pd.DataFrame]], float]
    value: float
    tol: float  # absolute
    why: str
    page: str  # relative to docs/
    shown: str  # text the page shows for this number


def _pitch(r: dict[str, pd.DataFrame]) -> pd.DataFrame:
    return r["pitch-problem"]


def _thesis_row(r: dict[str, pd.DataFrame]) -> pd.Series:
    df = _pitch(r)
    row = df[
        np.isclose(df.body_mass_kg, 5.1066)
        & np.isclose(df.spring_k_n_per_m, 3500)
        & np.isclose(df.lead_m, 0.005)
        & np.isclose(df.base_radius_m, 0.10)
    ]
    return row.iloc[0]


def _feasible_on_lead(lead_m: float) -> Callable[[dict[str, pd.DataFrame]], float]:
    return lambda r: float((_pitch(r).feasible & np.isclose(_pitch(r).lead_m, lead_m)).sum())


def _optimum(r: dict[str, pd.DataFrame]) -> pd.Series:
    """The optimiser's lightest feasible design (ties broken as `hopsweep optimise` prints them)."""
    from results.constraints import Objective, best

    objectives = [Objective("minimise", "total_mass_kg"), Objective("maximise", "energy_margin_j")]
    return best(r["pitch-optimise"], objectives)[0][1]


def _starts(r: dict[str, pd.DataFrame]) -> pd.DataFrame:
    d = r["pitch-optimise"]
    return d[d.source.astype(str).str.startswith("start")]


def _radius_status(radii: tuple[float, ...], status: str) -> Callable[[dict[str, pd.DataFrame]], float]:
    def share(r: dict[str, pd.DataFrame]) -> float:
        df = r["3d-base-radius"]
        rows = df[np.isin(np.round(df.base_radius_m, 6), radii)]
        return float((rows.status.astype(str) == status).mean())

    return share


def _run03_best(r: dict[str, pd.DataFrame]) -> pd.Series:
    df = r["3d-run-0.3"]
    return df[df.feasible].sort_values("velocity_error_m_per_s").iloc[0]


def _tilt_best(r: dict[str, pd.DataFrame]) -> pd.Series:
    d = r["3d-lightest-tilt"]
    searched = ~d.source.astype(str).str.startswith(("reference", "catalogue"))
    return d[d.feasible & searched].sort_values("total_mass_kg").iloc[0]


# fmt: off
EXPECTED: list[Expected] = [
    # The pitch problem: hopsweep run configs/pitch-problem.yaml (DC motor, the default)
    Expected("feasible designs", "pitch-problem", lambda r: float(_pitch(r).feasible.sum()),
             39, 0, EXACT, PITCH, "39 of 360"),
    Expected("feasible on the 5 mm lead", "pitch-problem", _feasible_on_lead(0.005),
             9, 0, EXACT, PITCH, "9 on the CARE33H's 5 mm lead"),
    Expected("feasible on the 10 mm lead", "pitch-problem", _feasible_on_lead(0.01),
             18, 0, EXACT, PITCH, "18 on 10 mm"),
    Expected("feasible on the 20 mm lead", "pitch-problem", _feasible_on_lead(0.02),
             12, 0, EXACT, PITCH, "12 on 20 mm"),
    Expected("too_few_hops designs", "pitch-problem",
             lambda r: float((_pitch(r).status.astype(str) == "too_few_hops").sum()),
             26, 0, EXACT, PITCH, "26 designs make fewer than 3 hops"),
    Expected("thesis design: energy margin (J per hop)", "pitch-problem",
             lambda r: float(_thesis_row(r).energy_margin_j),
             -0.181, 0.0005, PRINTED, PITCH, "-0.181 J"),
    Expected("thesis design: actuator work per stance (J)", "pitch-problem",
             lambda r: float(_thesis_row(r).actuator_work_per_stance_j),
             0.955, 0.0005, PRINTED, PITCH, "0.955 J"),
    Expected("thesis design: battery energy per hop (J)", "pitch-problem",
             lambda r: float(_thesis_row(r).electrical_energy_per_hop_j),
             2.31, 0.005, PRINTED, PITCH, "2.31 J per hop from the battery"),
    Expected("thesis design: stance time (s)", "pitch-problem",
             lambda r: float(_thesis_row(r).stance_time_s),
             0.143, 0.0005, PRINTED, PITCH, "0.143 s"),
    Expected("feasible designs: largest duty cycle used", "pitch-problem",
             lambda r: float(_pitch(r)[_pitch(r).feasible].duty_cycle_used.max()),
             0.058, 0.0005, PRINTED, PITCH, "0.46-5.8 %"),
    Expected("feasible designs: hottest steady winding (C)", "pitch-problem",
             lambda r: float(_pitch(r)[_pitch(r).feasible].winding_temperature_c.max()),
             40.4, 0.05, PRINTED, PITCH, "26.2-40.4 °C"),
    Expected("thesis design: duty cycle used", "pitch-problem",
             lambda r: float(_thesis_row(r).duty_cycle_used),
             0.0021, 0.00005, PRINTED, PITCH, "uses 0.21 %"),
    Expected("largest energy margin on the grid (J per hop)", "pitch-problem",
             lambda r: float(_pitch(r)[_pitch(r).feasible].energy_margin_j.max()),
             2.239, 0.0005, PRINTED, PITCH, "+2.239 J"),
    # The optimiser: hopsweep optimise configs/pitch-problem.yaml
    Expected("optimiser: feasible starts (of 8)", "pitch-optimise",
             lambda r: float(_starts(r).feasible.sum()),
             6, 0, EXACT, PITCH, "6 of 8 starts"),
    Expected("optimiser: lightest design's spring (N/m)", "pitch-optimise",
             lambda r: float(_optimum(r).spring_k_n_per_m),
             2302, 0.01 * 2302, SEARCH, PITCH, "2302 N/m"),
    Expected("optimiser: lightest design's lead (mm)", "pitch-optimise",
             lambda r: 1e3 * float(_optimum(r).lead_m),
             15.7, 0.01 * 15.7, SEARCH, PITCH, "15.7 mm"),
    Expected("optimiser: lightest design's total mass (kg)", "pitch-optimise",
             lambda r: float(_optimum(r).total_mass_kg),
             2.3, 0.005, PRINTED, PITCH, "2.3 kg"),
    Expected("optimiser: lightest design's energy margin (J per hop)", "pitch-optimise",
             lambda r: float(_optimum(r).energy_margin_j),
             0.115, 0.01 * 0.115 + 0.0005, SEARCH, PITCH, "+0.115 J"),
    Expected("optimiser: lightest design's battery energy (J per hop)", "pitch-optimise",
             lambda r: float(_optimum(r).electrical_energy_per_hop_j),
             3.93, 0.01 * 3.93, SEARCH, PITCH, "3.93 J"),
    # 3D (--3d): hopsweep run configs/3d-base-radius.yaml, hopsweep run configs/3d-run-0.3.yaml
    Expected("3D: share of 0.01/0.03 m radii that fall", "3d-base-radius",
             _radius_status((0.01, 0.03), "fell"),
             1.0, 0, EXACT, HOP3D, "0.01 and 0.03 m fall for every gain"),
    Expected("3D: share of 0.06-0.40 m radii that hop", "3d-base-radius",
             _radius_status((0.06, 0.10, 0.15, 0.25, 0.40), "ok"),
             1.0, 0, EXACT, HOP3D, "0.06-0.40 m hop for every gain"),
    Expected("3D 0.3 m/s: designs within 10% under 20 deg", "3d-run-0.3",
             lambda r: float(r["3d-run-0.3"].feasible.sum()),
             11, 0, EXACT, HOP3D, "11 of 64 designs"),
    Expected("3D 0.3 m/s: best design's speed (m/s)", "3d-run-0.3",
             lambda r: float(_run03_best(r).mean_velocity_x_m_per_s),
             0.304, 0.0005, PRINTED, HOP3D, "0.304 m/s"),
    # 3D recipes on the page (--3d): its in-place.yaml and run-speed.yaml, run as the page shows them
    Expected("3D in place, CARE33H from 1 deg: peak tilt (deg)", "in-place",
             lambda r: float(r["in-place"].max_tilt_deg.iloc[0]),
             3.4, 0.05, PRINTED, HOP3D, "3.4 deg of tilt"),
    Expected("3D in place, 20 mm lead from 5 deg: peak tilt (deg)", "in-place",
             lambda r: float(r["in-place"].max_tilt_deg.iloc[1]),
             11.2, 0.05, PRINTED, HOP3D, "peaks at 11.2 deg"),
    Expected("3D in place, 20 mm lead from 5 deg: drift (mm)", "in-place",
             lambda r: 1e3 * float(r["in-place"].drift_m.iloc[1]),
             148, 0.5, PRINTED, HOP3D, "148 mm of drift"),
    Expected("3D running, commanded 0.10 m/s: speed (m/s)", "run-speed-0.1",
             lambda r: float(r["run-speed-0.1"].mean_velocity_x_m_per_s.iloc[0]),
             0.093, 0.0005, PRINTED, HOP3D, "| 0.10 m/s | 0.093 m/s |"),
    Expected("3D running, commanded 0.13 m/s: speed (m/s)", "run-speed-0.13",
             lambda r: float(r["run-speed-0.13"].mean_velocity_x_m_per_s.iloc[0]),
             0.119, 0.0005, PRINTED, HOP3D, "| 0.13 m/s | 0.119 m/s |"),
    Expected("3D running, commanded 0.15 m/s: speed (m/s)", "run-speed-0.15",
             lambda r: float(r["run-speed-0.15"].mean_velocity_x_m_per_s.iloc[0]),
             0.135, 0.0005, PRINTED, HOP3D, "| 0.15 m/s | 0.135 m/s |"),
    Expected("3D running, commanded 0.20 m/s: falls (1 = fell)", "run-speed-0.2",
             lambda r: float(r["run-speed-0.2"].status.astype(str).iloc[0] == "fell"),
             1, 0, EXACT, HOP3D, "falls at 2.8 s"),
    # 3D search (--3d-search): hopsweep optimise configs/3d-lightest-tilt.yaml
    Expected("3D lightest under tilt: total mass (kg)", "3d-lightest-tilt",
             lambda r: float(_tilt_best(r).total_mass_kg),
             0.5459, 0.01 * 0.5459, SEARCH, HOP3D, "0.5459 kg"),
]
# fmt: on

# What produces each run: (command arguments, how its table is read, the flag that enables it).
RUNS: dict[str, tuple[list[str], str, str | None]] = {
    "pitch-problem": (["run", "configs/pitch-problem.yaml"], "", None),
    "pitch-optimise": (["optimise", "configs/pitch-problem.yaml"], "_optimise/designs.parquet", None),
    "3d-base-radius": (["run", "configs/3d-base-radius.yaml"], "", "3d"),
    "3d-run-0.3": (["run", "configs/3d-run-0.3.yaml"], "", "3d"),
    # "{...}": a config shown on a page, written out by page_config (PAGE_CONFIGS below)
    "in-place": (["run", "{in-place}"], "", "3d"),
    "run-speed-0.1": (["run", "{run-speed-0.1}"], "", "3d"),
    "run-speed-0.13": (["run", "{run-speed-0.13}"], "", "3d"),
    "run-speed-0.15": (["run", "{run-speed-0.15}"], "", "3d"),
    "run-speed-0.2": (["run", "{run-speed-0.2}"], "", "3d"),
    "3d-lightest-tilt": (
        ["optimise", "configs/3d-lightest-tilt.yaml"],
        "_optimise/designs.parquet",
        "3d_search",
    ),
}
# Both pitch commands share one folder: optimise writes _optimise/ beside the grid's rows.
FOLDER = {"pitch-optimise": "pitch-problem"}
# Configs shown on a page but not shipped: (page, the config's name, a text substitution or None). The
# script runs the page's YAML block whose first line is `name: <name>`, so it runs what the page shows.
PAGE_CONFIGS: dict[str, tuple[str, str, tuple[str, str] | None]] = {
    "in-place": (HOP3D, "in-place", None),
    **{
        f"run-speed-{v}": (HOP3D, "run-speed", ("[0.1, 0.0]", f"[{v}, 0.0]"))
        for v in ("0.1", "0.13", "0.15", "0.2")
    },
}


def page_config(key: str, folder: Path) -> Path:
    """Write the YAML block that PAGE_CONFIGS[key] names, from its page, into `folder`; return its path."""
    page, name, sub = PAGE_CONFIGS[key]
    blocks = re.findall(r"```yaml\n(.*?)```", (DOCS / page).read_text(encoding="utf-8"), flags=re.S)
    found = [b for b in blocks if b.startswith(f"name: {name}\n")]
    if len(found) != 1:
        raise SystemExit(f"{page}: expected one YAML block starting 'name: {name}', found {len(found)}")
    text = found[0] if sub is None else found[0].replace(*sub)
    if sub is not None and sub[1] not in text:
        raise SystemExit(f"{page}: the {name} block has no {sub[0]!r} to replace")
    path = folder / f"{key}.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def hopsweep(args: list[str], output: Path) -> None:
    """Run one hopsweep command (this interpreter's package) into `output`; stop on a failure."""
    cmd = [sys.executable, "-c", "from sweep.cli import main; main()", *args, "--output", str(output)]
    cmd.append("--resume")  # runs into an empty folder; a kept folder's finished run is read, not re-run
    print("$ hopsweep " + " ".join([*args, "--output", str(output)]), flush=True)
    done = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if done.returncode != 0:
        print(done.stdout[-4000:])
        raise SystemExit(f"hopsweep {args[0]} exited {done.returncode}")


def check_pages(expected: list[Expected]) -> list[str]:
    """The expectations whose page no longer shows their text."""
    missing = []
    for e in expected:
        text = (DOCS / e.page).read_text(encoding="utf-8")
        if e.shown not in text:
            missing.append(f"{e.page} does not show {e.shown!r} ({e.name})")
    return missing


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--3d", dest="d3", action="store_true", help="also the 3D sweeps and recipes (~15 min)")
    p.add_argument("--3d-search", dest="d3_search", action="store_true", help="also the 3D search (~10 min)")
    p.add_argument("--keep", type=Path, help="keep the run folders here (reused on the next call)")
    a = p.parse_args(argv)
    enabled = {None, *(["3d"] if a.d3 else []), *(["3d_search"] if a.d3_search else [])}
    wanted = [e for e in EXPECTED if RUNS[e.run][2] in enabled]

    missing = check_pages(wanted)
    for m in missing:
        print("page:", m)

    with tempfile.TemporaryDirectory(prefix="hopsweep-reproduce-") as tmp:
        base = a.keep or Path(tmp)
        tables: dict[str, pd.DataFrame] = {}
        for key in dict.fromkeys(e.run for e in wanted):
            args, table, _ = RUNS[key]
            folder = base / FOLDER.get(key, key)
            if key in PAGE_CONFIGS:
                base.mkdir(parents=True, exist_ok=True)
                args = [args[0], str(page_config(key, base))]
            hopsweep(args, folder)
            tables[key] = pd.read_parquet(folder / table if table else folder)

        moved = 0
        print(f"\n{'number':58} {'page':>10} {'now':>10} {'tolerance':>10}")
        for e in wanted:
            now = e.measure(tables)
            ok = abs(now - e.value) <= e.tol
            moved += not ok
            print(f"{e.name:58} {e.value:>10.5g} {now:>10.5g} {e.tol:>10.3g}  {'ok' if ok else 'MOVED'}")
        print("\ntolerances: " + "; ".join(sorted({e.why for e in wanted})))
    if moved:
        print(f"{moved} number(s) moved beyond their tolerance: re-measure and update the page and EXPECTED")
        return 1
    return 2 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
