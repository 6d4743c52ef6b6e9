"""`hopsweep report`: a run folder -> report.html (self-contained) + report.md with its figures.

Reads only the run folder; the few top designs are re-simulated at full time resolution in native
MuJoCo (`mjx_model.trajectory`) for the hop trajectories and the energy budget.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from design import figures
from design.document import Document, fmt
from design.settings import ReportSpec
from mjx_model import trajectory
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.params import Design, DesignError
from results import analyse
from results import constraints as cons
from results.analyse import Run, RunFolderError

DEFAULT_DIR = "_report"
"""The report's folder inside the run folder (pyarrow's dataset discovery skips names starting with '_')."""
TOP_TABLE_ROWS = 8
"""Rows of the top-designs table."""
MAX_MAP_PARAMETERS = 4
"""Feasible-region maps cover pairs of at most this many varied parameters (the most sensitive)."""
CROSS_CHECK_METRICS = (
    "stance_time_s",
    "apex_first_m",
    "apex_last_m",
    "actuator_work_per_stance_j",
    "energy_loss_per_hop_j",
    "energy_margin_j",
)


@dataclass(frozen=True)
class Settings:
    """What the report needs of the run's config, parsed by the caller (sweep.config): `report:`, and the
    engine options and controller for the re-simulated trajectories."""

    report: ReportSpec
    options: EngineOptions
    controller: Controller


def designs_of(rows: pd.DataFrame) -> Design:
    """The designs of some result rows, as a batch.

    Args:
      rows: result rows (every Design field is a column).

    Returns:
      A Design batch in row order.

    Raises:
      RunFolderError: a missing design column or a non-physical value.
    """
    missing = [f for f in Design.field_names() if f not in rows.columns]
    if missing:
        raise RunFolderError(f"the run's data lacks design column {missing[0]}")
    try:
        return Design.from_columns({f: rows[f].to_numpy(dtype=float) for f in Design.field_names()})
    except DesignError as e:
        raise RunFolderError(f"a design in the run's data is not valid: {e}") from e


def _design_title(rank: int, row: pd.Series, params: list[str]) -> str:
    shown = ", ".join(f"{figures.label(p).split(' (')[0]} {fmt(row[p])}" for p in params[:4])
    return f"#{rank}: " + (shown or "the run's design") + ("" if row["feasible"] else " (infeasible)")


def _question(doc: Document, run: Run, a: analyse.Analysis, opts: EngineOptions) -> None:
    cfg, rows = run.config, a.rows
    doc.heading("The question")
    params = analyse.varied_parameters(rows)
    spec = cfg.get("design") or {}
    space = pd.DataFrame(
        [
            {
                "parameter": p,
                "specification": json.dumps(spec[p]) if p in spec else "(from the actuator)",
                "min": rows[p].min(),
                "max": rows[p].max(),
                "values": rows[p].nunique(),
            }
            for p in params
        ],
        columns=["parameter", "specification", "min", "max", "values"],
    )
    n = len(run.rows)
    doc.text(
        f"{n} designs over {len(params)} varied parameter(s)"
        + (f", actuator {spec['actuator']}" if isinstance(spec.get("actuator"), str) else "")
        + "."
    )
    if params:
        doc.table(space)
    fixed = analyse.fixed_parameters(rows)
    doc.text("Fixed parameters:")
    items = [(k, fmt(v)) for k, v in fixed.items()]
    half = (len(items) + 2) // 3
    cols = [items[i * half : (i + 1) * half] for i in range(3)]
    doc.table(
        pd.DataFrame(
            {
                f"{name} {j + 1}": [c[i][k] if i < len(c) else "" for i in range(half)]
                for j, c in enumerate(cols)
                for k, name in ((0, "parameter"), (1, "value"))
            }
        )
    )
    ctl = cfg.get("controller") or {}
    doc.text(
        f"Engine **{run.manifest.get('engine', cfg.get('engine', '?'))}**, mode `{opts.mode}`, "
        f"{opts.duration_s:g} s simulated at a {opts.timestep_s * 1e3:g} ms timestep "
        f"(solver iterations {opts.iterations}, line-search iterations {opts.ls_iterations}); "
        f"controller `{ctl.get('kind', 'ramp')}`"
        + (f" aiming the apex at {ctl['target_apex_m']} m" if ctl.get("kind") == "energy" else "")
        + "."
    )
    if run.constraints:
        doc.text(
            "Constraints (a design is feasible when it meets all of them and its simulation ran "
            "without diverging or falling):"
        )
        doc.table(pd.DataFrame([{"constraint": _describe(k, v)} for k, v in run.constraints.items()]))
    if run.objectives:
        doc.text("Objectives: " + "; ".join(f"{s} `{c}`" for c, s in run.objectives) + ".")


def _describe(key: str, spec: dict[str, Any]) -> str:
    try:
        return cons.Constraint.parse(key, spec.get("min"), spec.get("max")).describe()
    except cons.ConstraintError:
        return f"{key}: {spec}"


def _summary_text(run: Run, rows: pd.DataFrame) -> str:
    constraints = [cons.Constraint.parse(k, v.get("min"), v.get("max")) for k, v in run.constraints.items()]
    objectives = [cons.Objective(s, c) for c, s in run.objectives]
    return cons.format_summary(cons.summarise(rows.reset_index(drop=True), constraints, objectives))


def _sensitivity_order(a: analyse.Analysis, params: list[str]) -> list[str]:
    """The varied parameters, the most influential first (largest |Spearman rho| over the targets)."""
    s = a.sensitivity
    if s.empty:
        return params
    strength = s.assign(r=s["spearman_rho"].abs()).groupby("parameter")["r"].max()
    return sorted(params, key=lambda p: -np.nan_to_num(strength.get(p, 0.0)))


def build(run_dir: str | Path | Run, settings: Settings, out_dir: str | Path | None = None) -> dict:
    """Write the report of a run folder.

    Args:
      run_dir: the run folder (or the Run already loaded from it).
      settings: the `report:` section, engine options and controller of the run's config.
      out_dir: where to write report.html, report.md and figures/ (default: <run_dir>/_report; the
        leading underscore keeps `pandas.read_parquet(run_dir)` from reading the figures as data).

    Returns:
      Paths written: "html", "markdown", "figures" (the folder).

    Raises:
      RunFolderError: the run folder cannot be read or its config cannot be re-simulated.
    """
    run = run_dir if isinstance(run_dir, Run) else analyse.load_run(run_dir)
    a = analyse.analyse(run)
    rows = a.rows
    params = analyse.varied_parameters(rows)
    name = run.config.get("name") or run.path.name
    doc = Document(f"hopsweep report: {name}")
    n_feasible = int(rows["feasible"].sum())
    doc.text(_summary_text(run, rows).replace("\n", ". ") + ".", lead=True)
    for note in a.notes:
        doc.text(f"Note: {note}.")
    _question(doc, run, a, settings.options)

    doc.heading("Results at a glance")
    doc.table(a.counts.assign(share=[f"{v:.1%}" for v in a.counts["share"]]))
    if run.constraints:
        doc.text(
            "How each constraint binds (excluded: designs whose margin is negative, or not computed; "
            "sole: designs excluded by this constraint alone; nearest miss in the constraint's units):"
        )
        doc.table(a.constraints.assign(excluded_share=[f"{v:.1%}" for v in a.constraints["excluded_share"]]))

    doc.heading("Feasible region")
    if params and run.constraints:
        shown = [p for p in params if p in _sensitivity_order(a, params)[:MAX_MAP_PARAMETERS]]
        names = {k: f"fails {_describe(k, v)}" for k, v in run.constraints.items()}
        doc.figure(
            "feasible_region",
            figures.feasible_region(rows, analyse.binding_labels(run, rows), shown, names),
            f"Feasibility over pairs of the varied parameters ({n_feasible} of {len(rows)} designs "
            "feasible). A cell is green if any design in it is feasible; otherwise it takes the "
            "colour of the constraint that rules most of its designs out (the one that excludes "
            "the most designs overall, where several do). Numbers: share of the cell's designs "
            "that are feasible; white cells hold no design.",
        )
    else:
        doc.text("The run varies no parameter or has no constraints: there is no region to map.")

    top = analyse.top_designs(run, rows, n=TOP_TABLE_ROWS)
    doc.heading("Pareto front and top designs")
    if run.objectives and n_feasible:
        front = np.zeros(len(rows), dtype=bool)
        feasible_idx = np.flatnonzero(rows["feasible"].to_numpy())
        front[feasible_idx[analyse.pareto_mask(rows.iloc[feasible_idx], run.objectives)]] = True
        doc.figure(
            "pareto",
            figures.pareto(rows, run.objectives, front, top),
            f"The objectives of every design that ran; {int(front.sum())} feasible designs are on "
            "the Pareto front (none of the others is at least as good in every objective).",
        )
    elif not n_feasible:
        doc.text("No design is feasible: the table lists those that miss the constraints by least.")
    shown_cols = ["variant"] if "variant" in rows.columns else []
    shown_cols += [c for c in ("actuator", *params) if c in rows.columns]
    shown_cols += [c for c, _ in run.objectives if c not in shown_cols]
    shown_cols += [
        c
        for c in (
            "feasible",
            "n_hops",
            "stance_time_s",
            "apex_last_m",
            "energy_margin_j",
            "actuator_work_per_stance_j",
        )
        if c not in shown_cols
    ]
    table = top[shown_cols].copy()
    table.insert(0, "rank", [f"#{i}" for i in range(1, len(top) + 1)])
    doc.table(table)

    if not a.sensitivity.empty:
        doc.heading("Sensitivities")
        doc.figure(
            "sensitivity",
            figures.sensitivity(a.sensitivity),
            "Spearman rank correlation between each metric and each varied parameter over the designs "
            "that ran (robust to the ruggedness of hop metrics), with the standardised regression "
            "coefficient of a linear fit on all varied parameters in brackets.",
        )

    _trajectory_sections(doc, run, rows, top, params, settings)

    if settings.report.bode:
        doc.heading("Thesis transfer function (7.8)")
        doc.figure(
            "bode",
            figures.bode(),
            "Bode plot of H(s) = 1/(M s² + c s + k) with the thesis's M = 50 kg, c = 500 N s/m, "
            "k = 1000 N/m (its figure 7.7): -60 dB (1/k) at low frequency, real poles at -2.76 and "
            "-7.24 rad/s (damping ratio 1.118, so no resonance peak).",
        )

    _provenance(doc, run)
    return doc.write(Path(out_dir) if out_dir is not None else run.path / DEFAULT_DIR)


def _trajectory_sections(
    doc: Document, run: Run, rows: pd.DataFrame, top: pd.DataFrame, params: list[str], settings: Settings
) -> None:
    """Hop trajectories, the actuation and energy budget of the best design, and the pitch problem."""
    ran = top[top["status"] == "ok"].head(settings.report.top_designs)
    c = settings.controller
    if not ran.empty:
        tr = trajectory.simulate(designs_of(ran), c, settings.options)
        titles = [_design_title(i + 1, r, params) for i, (_, r) in enumerate(ran.iterrows())]
        doc.heading("Hop trajectories")
        doc.figure(
            "trajectories",
            figures.trajectories(tr.series, titles),
            "Base height and foot clearance against time of the top designs, re-simulated at every "
            "timestep in native MuJoCo with the sweep's controller (thesis figures 7.3, 7.6, 7.10 "
            "and 7.13 show the same view of the thesis's models); shaded while the foot is on the "
            "ground.",
        )
        check = pd.DataFrame(
            [
                {"design": f"#{i + 1}", "metric": m, "sweep": r[m], "re-simulated": tr.metrics[m].iloc[i]}
                for i, (_, r) in enumerate(ran.iterrows())
                for m in CROSS_CHECK_METRICS
                if m in r.index
            ]
        )
        doc.text(
            f"The sweep's metrics ({run.manifest.get('engine', '?')} engine) beside the native "
            "re-simulation's, for the same designs:"
        )
        doc.table(check)
        best = ran.iloc[0]
        s0 = tr.series[tr.series["design"] == 0]
        doc.heading("Actuation and energy budget of the best design")
        doc.figure(
            "actuation",
            figures.actuation(s0, float(best.get("actuator_force_n", np.nan)), titles[0] + ": actuation"),
            "Spring compression, the actuators' commanded and actual extension (mean of the three) "
            "and their force, with the rated force of one actuator.",
        )
        hops = tr.hops[tr.hops["design"] == 0]
        if np.isfinite(hops["delta_energy_j"]).any():
            doc.figure(
                "energy_budget",
                figures.energy_budget(
                    hops, float(best.get("thesis_energy_estimate_j", np.nan)), titles[0] + ": energy per hop"
                ),
                "Per hop (touchdown to touchdown): the actuators' work in, each loss out, the net change "
                "of mechanical energy, and the residual of the balance (change minus work plus losses).",
            )
        else:
            doc.text("The best design completed no whole hop in the re-simulation: no energy budget.")
    if c.kind != "none" and np.isfinite(rows["actuator_work_per_stance_j"]).any():
        doc.heading("The pitch problem")
        highlight = ran.iloc[0] if not ran.empty else None
        doc.figure(
            "pitch_problem",
            figures.pitch_problem(rows, highlight),
            "The thesis's estimate of the actuator's energy per stance, ½ k x² with x the rated speed "
            "times π√(M/k) (6.2), against the work the actuators do per stance in simulation and the "
            "energy lost per hop. Above the dashed line the thesis underestimates the work.",
        )
        ok = rows[rows["status"] == "ok"]
        ratio = (
            (ok["actuator_work_per_stance_j"] / ok["thesis_energy_estimate_j"])
            .replace([np.inf, -np.inf], np.nan)
            .dropna()
        )
        if len(ratio):
            doc.text(
                f"Simulated work per stance over the thesis's estimate: median {ratio.median():.3g}, "
                f"range {ratio.min():.3g} to {ratio.max():.3g} over {len(ratio)} designs that ran."
            )


def _provenance(doc: Document, run: Run) -> None:
    m = run.manifest
    doc.heading("Provenance")
    chunks = m.get("chunks") or {}
    chunks = list(chunks.values()) if isinstance(chunks, dict) else list(chunks)
    statuses = pd.Series([c.get("status", "?") for c in chunks]).value_counts().to_dict() if chunks else {}
    engine_s = sum(float(c.get("engine_s", 0.0)) for c in chunks)
    wall_s = sum(float(c.get("wall_s", 0.0)) for c in chunks)
    facts = [
        ("run folder", str(run.path)),
        ("status", m.get("status", "?")),
        ("config hash", m.get("config_hash", "?")),
        ("config file", m.get("config_source", "?")),
        ("engine", m.get("engine", "?")),
        ("engine options", json.dumps(m.get("engine_options", {}))),
        ("controller", json.dumps(m.get("controller", {}))),
        ("schema version", m.get("schema_version", "?")),
        ("started (UTC)", m.get("started_utc", "?")),
        ("finished (UTC)", m.get("finished_utc", "?")),
        ("sessions", len(m.get("sessions") or [])),
        (
            "chunks",
            f"{m.get('n_chunks', '?')} chunks of up to {m.get('chunk_size', '?')} variants; "
            + (", ".join(f"{n} {s}" for s, n in statuses.items()) or "none recorded"),
        ),
        ("chunk time", f"{engine_s:.3g} s in the engine, {wall_s:.3g} s in all"),
        ("platform", json.dumps(m.get("platform", {}))),
    ]
    facts += [(f"version: {k}", v) for k, v in (m.get("versions") or {}).items()]
    doc.table(pd.DataFrame(facts, columns=["item", "value"]).astype(str))
    doc.text("The config as run:")
    doc.pre(m.get("config_yaml") or yaml.safe_dump(run.config, sort_keys=False))
