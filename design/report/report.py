"""`hopsweep report`: a run folder -> report.html (self-contained) + report.md with its figures.

Reads only the run folder; the few top designs and the config's reference design are re-simulated at
full time resolution in native MuJoCo (`mjx_model.trajectory`) for the hop trajectories and the energy
budgets. Each section is its own function and copes with a run where nothing is feasible, nothing ran
with status ok, or there is a single design.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from design.report import controllers, figures, figures3d, interactive, report_scenarios, video
from design.report.document import Document, fmt
from design.settings import ReportSpec
from mjx_model import params as mparams
from mjx_model import timestep, trajectory
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.params import CATALOGUE_FIELDS, Design, DesignError
from results import analyse, step_check
from results import constraints as cons
from results.analyse import Run, RunFolderError
from results.layout import REPORT_DIR
from results.sensitivity import Sensitivity

DEFAULT_DIR = REPORT_DIR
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
TOP_COLUMNS = (
    "feasible",
    "status",
    "n_hops",
    "stance_time_s",
    "apex_last_m",
    "energy_margin_j",
    "actuator_work_per_stance_j",
)
"""Metrics of the top-designs table, after the variant, the varied parameters and the objectives."""
LOG_SPECS = ("logspace", "loguniform")
"""Design-space specifications whose parameter is drawn on log axes."""
REFERENCE_MATCH_RTOL = 1e-9
"""A run's row is the reference design when each of the reference's values matches it this closely."""
GAIN_COLUMNS = ("foot_placement_gain_s", "attitude_kp_n_m_per_rad", "attitude_kd_n_m_s_per_rad")
"""Raibert gains a 3D map puts against the base radius where the run varies them as columns."""
MAX_GAIN_MAPS = 2
"""A 3D run gets at most this many base-radius maps (one per varied gain)."""
FILMSTRIP_FRAMES = 6
MAX_VALUES_DESCRIBED = 8
"""A 3D map's caption spells out what happened at each value of its x parameter up to this many."""


@dataclass(frozen=True)
class Settings:
    """What the report needs of the run's config, parsed by the caller (sweep.config): `report:`, and the
    engine options and controller for the re-simulated trajectories."""

    report: ReportSpec
    options: EngineOptions
    controller: Controller
    sensitivity: Sensitivity | None = None
    """The run's global indices, where it was sampled for them (`sampling: saltelli` or `morris`)."""


@dataclass
class _Report:
    """What every section reads: the run, its analysis and the re-simulated designs."""

    run: Run
    a: analyse.Analysis
    settings: Settings
    doc: Document
    params: list[str]
    log_params: set[str]
    top: pd.DataFrame
    ran: pd.DataFrame  # the top designs re-simulated (status ok), best first
    titles: list[str]  # one per re-simulated design: ran's, then the reference's
    tr: trajectory.Trajectories | None
    reference: pd.Series | None = None  # the reference design's row (the run's own, or re-simulated)
    reference_source: str = ""  # where its row comes from, for the text
    reference_index: int | None = None  # its design number in tr
    notes: list[str] = field(default_factory=list)

    @property
    def rows(self) -> pd.DataFrame:
        return self.a.rows

    @property
    def n_ok(self) -> int:
        return int((self.rows["status"] == cons.RowStatus.OK).sum())

    @property
    def n_feasible(self) -> int:
        return int(self.rows["feasible"].sum())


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


def _design_title(rank: int | str, row: pd.Series, params: list[str]) -> str:
    shown = ", ".join(f"{figures.label(p).split(' (')[0]} {fmt(row[p])}" for p in params[:4])
    head = f"#{rank}" if isinstance(rank, int) else rank
    return f"{head}: " + (shown or "the run's design") + ("" if row["feasible"] else " (infeasible)")


def _describe(key: str, spec: dict[str, Any]) -> str:
    try:
        return cons.Constraint.parse(key, spec.get("min"), spec.get("max")).describe()
    except cons.ConstraintError:
        return f"{key}: {spec}"


def _sensitivity_order(a: analyse.Analysis, params: list[str]) -> list[str]:
    """The varied parameters, the most influential first (largest |Spearman rho| over the targets)."""
    s = a.sensitivity
    if s.empty:
        return params
    strength = s.assign(r=s["spearman_rho"].abs()).groupby("parameter")["r"].max()
    return sorted(params, key=lambda p: -np.nan_to_num(strength.get(p, 0.0)))


def _log_parameters(run: Run, rows: pd.DataFrame, params: list[str]) -> set[str]:
    """Parameters drawn on log axes: given by logspace or loguniform, or spread like a log grid."""
    spec = run.config.get("design") or {}
    by_spec = {p for p in params if isinstance(spec.get(p), dict) and set(spec[p]) & set(LOG_SPECS)}
    return by_spec | {p for p in params if figures.log_spaced(rows[p])}


def reference_values(run: Run, settings: Settings) -> dict[str, float]:
    """The config's reference design: `report.reference`, else `optimise.reference` (may be empty)."""
    if settings.report.reference:
        return dict(settings.report.reference)
    return dict(((run.config.get("optimise") or {}).get("reference")) or {})


def _matching_row(rows: pd.DataFrame, values: dict[str, float]) -> pd.Series | None:
    """The first row (by variant) whose every reference value matches, or None."""
    match = np.ones(len(rows), dtype=bool)
    for k, v in values.items():
        match &= np.isclose(rows[k].to_numpy(dtype=float), float(v), rtol=REFERENCE_MATCH_RTOL, atol=0.0)
    return rows[match].iloc[0] if match.any() else None


def _nearest_row(rows: pd.DataFrame, values: dict[str, float]) -> pd.Series:
    """The row nearest the reference in its given values (each scaled by its spread in the run)."""
    d = np.zeros(len(rows))
    for k, v in values.items():
        x = rows[k].to_numpy(dtype=float)
        d += ((x - float(v)) / (np.ptp(x) or abs(float(v)) or 1.0)) ** 2
    return rows.iloc[int(np.argmin(d))]


def _reference_design(
    rows: pd.DataFrame, values: dict[str, float]
) -> tuple[Design, pd.Series, pd.Series | None]:
    """(the reference as a Design, the row it was built on, the run's own row of it or None)."""
    own = _matching_row(rows, values)
    base = own if own is not None else _nearest_row(rows, values)
    design = designs_of(pd.DataFrame([base])).row(0)
    try:
        design = dataclasses.replace(design, **{k: float(v) for k, v in values.items()}).validated()
    except (DesignError, TypeError) as e:
        raise RunFolderError(f"the config's reference design is not valid: {e}") from e
    return design, base, own


def _resimulated_row(
    run: Run, design: Design, values: dict[str, float], base: pd.Series, metrics: pd.Series
) -> pd.Series:
    """A results row for a design the run does not hold, from its re-simulated metrics."""
    row: dict[str, Any] = {"variant": np.nan, "chunk": np.nan}
    # the run's catalogue name holds unless the reference changes what the catalogue sets
    row["actuator"] = None if set(values) & set(CATALOGUE_FIELDS) else base.get("actuator")
    row.update({k: float(np.ravel(v)[0]) for k, v in design.columns().items()})
    row.update({k: metrics[k] for k in metrics.index if k != "design"})
    row.update({k: float(np.ravel(v)[0]) for k, v in mparams.derived(design).items()})
    frame = pd.DataFrame([row])
    frame["status"] = cons.hop_status(frame["status"].to_numpy(), frame["n_hops"].to_numpy())
    frame = pd.concat([frame, cons.margins(frame, run.constraint_list())], axis=1)
    return frame.iloc[0]


def _prepare(run: Run, settings: Settings) -> _Report:
    """Analyse the run and re-simulate the top designs and the reference in one native batch."""
    a = analyse.analyse(run)
    rows = a.rows
    params = analyse.varied_parameters(rows)
    name = run.config.get("name") or run.path.name
    top = analyse.top_designs(run, rows, n=TOP_TABLE_ROWS)
    ran = top[top["status"] == cons.RowStatus.OK].head(settings.report.top_designs)
    titles = [_design_title(i + 1, r, params) for i, (_, r) in enumerate(ran.iterrows())]
    designs = [designs_of(ran).row(i) for i in range(len(ran))]
    values = reference_values(run, settings)
    reference = base = own = None
    if values:
        ref_design, base, own = _reference_design(rows, values)
        designs.append(ref_design)
    tr = (
        trajectory.simulate(Design.stack(designs), settings.controller, settings.options) if designs else None
    )
    r = _Report(run, a, settings, Document(f"hopsweep report: {name}"), params, set(), top, ran, titles, tr)
    r.log_params = _log_parameters(run, rows, params)
    if values:
        r.reference_index = len(designs) - 1
        if own is not None:
            reference = own
            r.reference_source = f"variant {int(own['variant'])} of the run" if "variant" in own else "a row"
        else:
            metrics = tr.metrics.iloc[r.reference_index]
            reference = _resimulated_row(run, designs[-1], values, base, metrics)
            r.reference_source = "not in the run's design space: re-simulated in native MuJoCo" + (
                f", its other parameters those of variant {int(base['variant'])}" if "variant" in base else ""
            )
        r.reference = reference
        r.titles.append(_design_title("reference", reference, params))
    return r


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
    r = _prepare(run, settings)
    for section in (
        _lead,
        _question,
        _at_a_glance,
        _failures,
        _what_matters,
        _feasible_region,
        _pareto_and_top,
        _scenario_spread,
        _hopping_3d,
        _sensitivities,
        _reference_section,
        _trajectories,
        _best_budget,
        _height_laws,
        _pitch_problem,
        _bode,
        _provenance,
    ):
        section(r)
    return r.doc.write(Path(out_dir) if out_dir is not None else run.path / DEFAULT_DIR)


def _summary(r: _Report) -> cons.Summary:
    return cons.summarise(r.rows.reset_index(drop=True), r.run.constraint_list(), r.run.objective_list())


def _margins(r: _Report) -> list[str]:
    """The run's margin columns, in the config's order of its constraints."""
    return [c for c in (cons.margin_name(k) for k in r.run.constraints) if c in r.rows.columns]


def _failed_constraints(r: _Report, row: pd.Series) -> list[str]:
    return [c.describe() for c in r.run.constraint_list() if not row[cons.margin_name(c.key)] >= 0.0]


def _reference_sentence(r: _Report) -> str:
    ref = r.reference
    values = ", ".join(f"{k} {fmt(float(v))}" for k, v in reference_values(r.run, r.settings).items())
    verdict = "feasible" if ref["feasible"] else "infeasible"
    if ref["status"] != cons.RowStatus.OK:
        verdict += f": {cons.STATUS_TEXT.get(ref['status'], ref['status'])}"
    elif not ref["feasible"]:
        verdict += ": fails " + "; ".join(_failed_constraints(r, ref))
    return (
        f"The reference design ({values}; {r.reference_source}): energy margin "
        f"{fmt(ref['energy_margin_j'])} J per hop (actuator work {fmt(ref['actuator_work_per_stance_j'])} J "
        f"against {fmt(ref['energy_loss_per_hop_j'])} J lost), {verdict}"
    )


def _lead(r: _Report) -> None:
    checked = step_check.read(r.run.path)
    marks = step_check.marks(checked) if checked is not None else {}
    text = cons.format_summary(_summary(r), marks)
    lines = [x for x in text.splitlines() if not x.startswith("warning:")]
    r.doc.text(". ".join(lines) + ".", lead=True)  # the warnings are among the notes below
    if r.reference is not None:
        r.doc.text(_reference_sentence(r) + ".", lead=True)
    for note in r.a.notes:
        r.doc.text(f"Note: {note}.")


def _acts_in_run(name: str, settings: Settings) -> bool:
    """Whether a Design field does anything in this run, by the scope its doc names: "(3D)" or
    "(vertical)" for one mode, "dc_motor:" for the DC motor's, "raibert:" for that controller's gains."""
    doc = Design.__dataclass_fields__[name].metadata.get("doc", "")
    mode = settings.options.mode
    return not (
        (doc.endswith("(3D)") and mode != "3d")
        or (doc.endswith("(vertical)") and mode != "vertical")
        or (doc.startswith("dc_motor:") and settings.options.actuator_model != "dc_motor")
        or (doc.startswith("raibert:") and settings.controller.kind != "raibert")
    )


def _question(r: _Report) -> None:
    run, rows, doc, opts = r.run, r.rows, r.doc, r.settings.options
    cfg, params = run.config, r.params
    doc.heading("The question")
    spec = cfg.get("design") or {}
    ctl_spec = cfg.get("controller") or {}
    space = pd.DataFrame(
        [
            {
                "parameter": p,
                "specification": json.dumps(spec[p])
                if p in spec
                else (
                    f"controller: {json.dumps(ctl_spec[p])}"
                    if p in ctl_spec
                    else ("(the controller's)" if p in mparams.CONTROLLER_FIELDS else "(from the actuator)")
                ),
                "min": rows[p].min(),
                "max": rows[p].max(),
                "values": rows[p].nunique(),
                "axes": "log" if p in r.log_params else "linear",
            }
            for p in params
        ],
        columns=["parameter", "specification", "min", "max", "values", "axes"],
    )
    doc.text(
        f"{len(run.rows)} designs over {len(params)} varied parameter(s)"
        + (f", actuator {spec['actuator']}" if isinstance(spec.get("actuator"), str) else "")
        + "."
    )
    if params:
        doc.table(space)
    fixed = analyse.fixed_parameters(rows)
    idle = [k for k in fixed if not _acts_in_run(k, r.settings)]
    doc.text(
        "Fixed parameters"
        + (
            f" (left out, as they do nothing in a `{opts.mode}` run with the `{opts.actuator_model}` "
            f"actuator model and the `{r.settings.controller.kind}` controller: " + ", ".join(idle) + ")"
            if idle
            else ""
        )
        + ":"
    )
    items = [(k, fmt(v)) for k, v in fixed.items() if k not in idle]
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
        f"{opts.duration_s:g} s simulated at "
        + (
            f"each design's step of the ladder {opts.timestep_s * 1e3:g} ms / 2^k"
            + (
                f" (in 3D at most {timestep.top_step_s(opts.timestep_s, opts.mode) * 1e3:g} ms)"
                if opts.mode == "3d"
                else ""
            )
            + " (column timestep_s) "
            if opts.auto_timestep
            else f"a {opts.timestep_s * 1e3:g} ms timestep "
        )
        + f"(solver iterations {opts.iterations}, line-search iterations {opts.ls_iterations}); "
        f"controller `{ctl.get('kind', 'ramp')}`"
        + (f" aiming the apex at {ctl['target_apex_m']} m" if ctl.get("kind") == "energy" else "")
        + "."
    )
    if run.constraints:
        doc.text(
            "Constraints (a design is feasible when it meets all of them and its simulation ran "
            f"without diverging or falling, with at least {cons.MIN_HOPS} hops):"
        )
        doc.table(pd.DataFrame([{"constraint": _describe(k, v)} for k, v in run.constraints.items()]))
    if run.objectives:
        doc.text("Objectives: " + "; ".join(f"{s} `{c}`" for c, s in run.objectives) + ".")


def _at_a_glance(r: _Report) -> None:
    doc, a = r.doc, r.a
    doc.heading("Results at a glance")
    doc.table(a.counts.assign(share=[f"{v:.1%}" for v in a.counts["share"]]))
    if (r.rows["status"] == cons.RowStatus.TOO_FEW_HOPS).any():
        doc.text(
            f"`{cons.RowStatus.TOO_FEW_HOPS}`: the design ran to the end but made fewer than "
            f"{cons.MIN_HOPS} hops, "
            "so its steady-state metrics (which skip the first hop, the drop's transient) rest on too "
            "little; a longer `duration_s` evaluates it if it was still hopping (one that sank and stopped "
            "stays `too_few_hops`)."
        )
    if r.run.constraints:
        doc.text(
            "How each constraint binds, among the designs with status ok (a design that is not ok is "
            "excluded by its status). Excluded: designs whose margin is negative, or not computed; sole: "
            "designs excluded by this constraint alone; nearest miss in the constraint's units:"
        )
        doc.table(a.constraints.assign(excluded_share=[f"{v:.1%}" for v in a.constraints["excluded_share"]]))


def _failures(r: _Report) -> None:
    """What happened to designs that diverged or fell: counts, and time to fall against each parameter."""
    rows = r.rows
    failed = rows["status"].isin(cons.STOPPED)
    if not failed.any():
        return
    doc = r.doc
    duration = r.settings.options.duration_s
    doc.heading("How the designs failed")
    counts = rows.loc[failed, "status"].value_counts()
    end = rows.loc[failed, "end_time_s"]
    text = (
        f"Of {len(rows)} designs, {cons.status_text(counts.to_dict())}, "
        + (
            f"after {fmt(end.min())} to {fmt(end.max())} s of the {duration:g} s simulated"
            if end.notna().any()
            else ""
        )
        + "."
    )
    s = r.a.sensitivity
    fall = s[(s["target"] == "end_time_s") & np.isfinite(s["spearman_rho"])] if not s.empty else s
    if len(fall):
        strongest = fall.loc[fall["spearman_rho"].abs().idxmax()]
        text += (
            f" The time to fall moves most with `{strongest['parameter']}` (Spearman rho "
            f"{strongest['spearman_rho']:+.2f} over all {int(strongest['n'])} designs)."
        )
    if r.settings.options.mode == "3d" and r.settings.controller.kind != "raibert":
        text += (
            f" The `{r.settings.controller.kind}` controller does not balance a 3D hopper: a tilted one "
            "falls (the `raibert` controller places the foot and holds the body's attitude)."
        )
    doc.text(text)
    if r.params:
        doc.figure(
            "time_to_fall",
            figures.time_to_fall(rows, r.params, duration, r.log_params, r.reference),
            "When each design fell or diverged (`end_time_s`), and its largest tilt, against each varied "
            "parameter; hollow markers ran to the end.",
        )


def _feasible_region(r: _Report) -> None:
    doc, run, rows, params = r.doc, r.run, r.rows, r.params
    doc.heading("Feasible region")
    if not (params and run.constraints):
        doc.text("The run varies no parameter or has no constraints: there is no region to map.")
        return
    if r.n_ok == 0:
        doc.text("No design ran with status ok, so no constraint was evaluated: there is no region to map.")
        return
    shown = [p for p in params if p in _sensitivity_order(r.a, params)[:MAX_MAP_PARAMETERS]]
    names = {k: f"fails {_describe(k, v)}" for k, v in run.constraints.items()}
    names.update({s: f"status {s}" for s in figures.STATUS_COLOURS})
    labels = analyse.binding_labels(run, rows)
    margins = _margins(r)
    doc.figure(
        "feasible_region",
        figures.feasible_region(rows, labels, shown, names, r.log_params, r.reference),
        f"Feasibility over pairs of the varied parameters ({r.n_feasible} of {len(rows)} designs "
        "feasible). The green part of a cell, from its bottom, is the share of the cell's designs that "
        "are feasible (the number); the rest takes the colour of what rules most of the others out: the "
        "constraint that excludes the most designs overall, where several do, or a status. White cells "
        "hold no design." + (" The star is the reference design." if r.reference is not None else ""),
        interactive.feasible_region(
            rows, labels, shown, margins, {"feasible": "feasible", **names}, r.log_params, r.reference
        ),
        f"Every design over pairs of the varied parameters ({r.n_feasible} of {len(rows)} feasible), "
        "coloured by what rules it out: the constraint that excludes the most designs overall, where "
        "several do, or its status; on a grid, the designs sharing a value spread a little about it. "
        "Hover over a design for its parameters and margins; draw a box or lasso on one map to pick "
        "designs on all of them; click a legend entry to hide it."
        + (" The star is the reference design." if r.reference is not None else ""),
    )
    doc.figure(
        "parallel",
        None,
        "Every design as a line from its varied parameters to its constraint margins (feasible where "
        "every margin is at least 0), coloured by what rules it out (the last axis: the constraint it "
        "fails first, or its status); drag along an axis to keep only the lines in that range, drag an "
        "axis's title to reorder. A margin never computed (the design did not run ok) sits at the foot "
        f"of its axis, '{interactive.NOT_RUN}'.",
        interactive.parallel(rows, labels, r.params, margins, r.log_params),
    )


def _pareto_and_top(r: _Report) -> None:
    doc, run, rows, top = r.doc, r.run, r.rows, r.top
    doc.heading("Pareto front and top designs")
    if run.objectives and r.n_feasible:
        front = np.zeros(len(rows), dtype=bool)
        feasible_idx = np.flatnonzero(rows["feasible"].to_numpy())
        front[feasible_idx[analyse.pareto_mask(rows.iloc[feasible_idx], run.objectives)]] = True
        doc.figure(
            "pareto",
            figures.pareto(rows, run.objectives, front, top, r.reference),
            f"The objectives of every design that ran; {int(front.sum())} feasible designs are on "
            "the Pareto front (none of the others is at least as good in every objective). Labels are "
            "ranks in the table below; ranks whose points coincide share a label."
            + (" The star is the reference design." if r.reference is not None else "")
            + (" Hover over a point for its design and margins." if len(run.objectives) > 1 else ""),
            interactive.pareto(rows, run.objectives, front, top, r.params, _margins(r), r.reference)
            if len(run.objectives) > 1
            else None,
        )
    elif not r.n_feasible and r.n_ok:
        doc.text("No design is feasible: the table lists those that ran and miss the constraints by least.")
    elif not r.n_ok:
        doc.text("No design ran with status ok: the table lists those that lasted longest.")
    cols = ["variant"] if "variant" in rows.columns else []
    cols += [c for c in ("actuator", *r.params) if c in rows.columns]
    cols += [c for c, _ in run.objectives if c not in cols]
    cols += [c for c in run.constraints if c not in cols and c in rows.columns]  # what the config bounds
    cols += [c for c in TOP_COLUMNS if c not in cols and c in rows.columns]
    cols += [c for c in ("end_time_s",) if not r.n_ok and c not in cols]
    table = top[cols].copy()
    ranks = [f"#{i}" for i in range(1, len(top) + 1)]
    if r.reference is not None:
        ref = r.reference
        same = [i for i, v in enumerate(top.get("variant", [])) if "variant" in ref and v == ref["variant"]]
        label = "reference" + (f" = {ranks[same[0]]}" if same else "")
        table = pd.concat([pd.DataFrame([ref[cols]]), table], ignore_index=True)
        ranks = [label, *ranks]
    table.insert(0, "rank", ranks)
    if "variant" in table:  # the re-simulated reference has none
        table["variant"] = ["-" if pd.isna(v) else str(int(v)) for v in table["variant"]]
    doc.table(table)


def _scenario_spread(r: _Report) -> None:
    report_scenarios.section(r.doc, r.run, r.top)


def _map_axes(r: _Report) -> list[tuple[str, str | None]]:
    """(x, y) of each 3D map: the base radius (else the first varied parameter) against each varied gain
    column, else against the varied parameter the metrics move with most; y None for a strip."""
    rows = r.rows
    varied = list(dict.fromkeys([*r.params, *(g for g in GAIN_COLUMNS if g in rows.columns)]))
    varied = [c for c in varied if rows[c].nunique(dropna=True) > 1]
    if not varied:
        return []
    x = "base_radius_m" if "base_radius_m" in varied else varied[0]
    gains = [g for g in GAIN_COLUMNS if g in varied and g != x][:MAX_GAIN_MAPS]
    if gains:
        return [(x, g) for g in gains]
    others = [p for p in _sensitivity_order(r.a, r.params) if p in varied and p != x]
    return [(x, others[0] if others else None)]


def _range(values: pd.Series, unit: str, digits: int = 2) -> str:
    v = values.dropna()
    if v.empty:
        return ""
    lo, hi = v.min(), v.max()
    return f"{lo:.{digits}f}{unit}" if np.isclose(lo, hi) else f"{lo:.{digits}f}-{hi:.{digits}f}{unit}"


def _outcome_by_value(rows: pd.DataFrame, column: str) -> str:
    """What happened at each value of `column`: statuses, hops and tilt of those ok, fall times."""
    parts = []
    for value, g in rows.groupby(column, sort=True):
        ok = g[g["status"] == cons.RowStatus.OK]
        bits = []
        if len(ok):
            hops, tilt = _range(ok["n_hops"], " hops", 0), _range(ok["max_tilt_deg"], "°", 1)
            bits.append(f"{len(ok)} ok ({hops}, max tilt {tilt})")
        for status, f in g[g["status"] != cons.RowStatus.OK].groupby("status"):
            when = _range(f["end_time_s"], " s") if status in cons.STOPPED else ""
            bits.append(f"{len(f)} {status}" + (f" at {when}" if when else ""))
        parts.append(f"{fmt(float(value))}: " + ", ".join(bits))
    return f"{figures.label(column)} — " + "; ".join(parts)


def _hopping_3d(r: _Report) -> None:
    """A 3D run: the base radius x gain map, the top designs' paths and attitude, and a filmstrip."""
    if r.settings.options.mode != "3d":
        return
    doc, run, rows = r.doc, r.run, r.rows
    doc.heading("Hopping in 3D")
    labels = analyse.binding_labels(run, rows)
    names = {k: f"ok, fails {_describe(k, v)}" for k, v in run.constraints.items()}
    names.update({s: cons.STATUS_TEXT.get(s, s) for s in figures.STATUS_COLOURS})
    names["feasible"] = "ok and feasible" if run.constraints else "ok"
    axes = _map_axes(r)
    if not axes:
        doc.text("The run varies no parameter: there is no map.")
    hop = rows[rows["status"] == cons.RowStatus.OK]
    for k, (px, py) in enumerate(axes):
        shared = len(rows.groupby([px] + ([py] if py else [])).size()) < len(rows)
        gain_note = (
            ""
            if py in GAIN_COLUMNS
            else " The controller's gains are not among the run's columns: "
            + (
                f"the map puts {figures.label(py)} on the other axis."
                if py
                else "a strip over one parameter."
            )
        )
        described = (
            " By " + _outcome_by_value(rows, px) + "."
            if rows[px].nunique() <= MAX_VALUES_DESCRIBED
            else (
                f" The designs with status ok span {figures.label(px)} {_range(hop[px], '', 3)}."
                if len(hop)
                else ""
            )
        )
        doc.figure(
            "status_map" + (f"_{k + 1}" if k else ""),
            figures3d.status_map(rows, labels, px, py, names, r.log_params),
            f"{len(hop)} of {len(rows)} designs hopped to the end of the {r.settings.options.duration_s:g} s "
            "run with status ok. Each cell is coloured by its designs' status, or, where they ran ok, by the "
            "constraint that rules them out (green: ok and feasible), and says how the design ended, its "
            "hop count and its largest body tilt"
            + (" (cells hold several designs: the others vary within a cell)" if shared else "")
            + "."
            + described
            + gain_note,
        )
    if r.ran.empty and not r.top.empty:  # nothing hopped: how the longest-lasting designs fell
        lasted = r.top.head(r.settings.report.top_designs)
        tr = trajectory.simulate(designs_of(lasted), r.settings.controller, r.settings.options)
        titles = [_design_title(i + 1, row, r.params) for i, (_, row) in enumerate(lasted.iterrows())]
        who = "longest-lasting designs (none ran with status ok)"
    elif r.tr is not None:
        tr, titles = r.tr, r.titles
        who = "top designs" + (" and the reference design" if r.reference is not None else "")
    else:
        doc.text("No design ran with status ok: no path to show.")
        return
    s = tr.series
    doc.figure(
        "paths_3d",
        figures3d.paths(s, titles, f"Horizontal paths of the {who} (top view, native MuJoCo)"),
        f"The centre of mass's path, seen from above, of the {who}, re-simulated at every timestep with the "
        "sweep's controller; crosses mark where the foot touched down, circles the release and squares "
        "the end. "
        + "; ".join(
            f"{t.split(':')[0]}: drift {1e3 * float(m['drift_m']):.1f} mm"
            + (
                f" over {int(m['n_hops'])} hop{'' if int(m['n_hops']) == 1 else 's'}"
                if np.isfinite(m.get("n_hops", np.nan))
                else ""
            )
            + (f", {m['status']} at {m['end_time_s']:.2f} s" if m["status"] in cons.STOPPED else "")
            for t, (_, m) in zip(titles, tr.metrics.iterrows(), strict=True)
            if np.isfinite(m.get("drift_m", np.nan))
        )
        + ".",
    )
    doc.figure(
        "attitude_3d",
        figures3d.attitudes(s, titles, f"Body tilt and leg angle of the {who}"),
        "The body's (base ring's) tilt from upright and the leg's angle from the vertical against time; "
        "the legend gives each design's largest of both. "
        + "; ".join(
            f"{t.split(':')[0]}: max tilt {g['base_tilt_deg'].max():.2f}°, max leg angle "
            f"{g['leg_angle_deg'].max():.2f}°"
            for t, (_, g) in zip(titles, s.groupby("design", sort=True), strict=True)
        )
        + ".",
    )
    _filmstrip(r)


def _filmstrip(r: _Report) -> None:
    """Frames of the best design's last whole hop, or a note where no headless OpenGL renders."""
    if r.ran.empty:
        return
    s0 = r.tr.series[r.tr.series["design"] == 0]
    td = s0.loc[s0["touchdown"].to_numpy(bool), "time_s"].to_numpy(float)
    span = (td[-2], td[-1]) if len(td) >= 2 else (s0["time_s"].iloc[0], s0["time_s"].iloc[-1])
    try:
        fig = video.filmstrip(
            designs_of(r.ran.iloc[[0]]),
            r.settings.options,
            r.tr,
            design=0,
            n_frames=FILMSTRIP_FRAMES,
            t_range_s=span,
            title=r.titles[0],
            width=240,
            height=240,
        )
    except (video.GLUnavailable, subprocess.TimeoutExpired) as e:
        r.doc.text(f"No filmstrip of the top design: headless rendering is not available here ({e}).")
        return
    r.doc.figure(
        "filmstrip",
        fig,
        "The top design (#1) through its "
        + ("last whole hop" if len(td) >= 2 else "run")
        + f", t = {span[0]:.2f} to {span[1]:.2f} s, in {FILMSTRIP_FRAMES} frames (MuJoCo, headless); the "
        f"camera follows the centre of mass and the floor grid is {video.GRID_M:g} m.",
    )


def _what_matters(r: _Report) -> None:
    s = r.settings.sensitivity
    if s is None or not s.outputs:
        return
    r.doc.heading("What matters")
    main = "total index ST" if s.method == "sobol" else "mean absolute elementary effect mu*"
    lines = []
    for name, per in s.outputs.items():
        key = "ST" if s.method == "sobol" else "mu_star"
        top = sorted(per, key=lambda p: -per[p][key])[:2]
        lines.append(f"{name}: " + ", ".join(f"{p} ({per[p][key]:.2f})" for p in top))
    r.doc.text(
        f"Which parameters move each output, by {main} ({s.method}, {s.samples} "
        f"{'base samples' if s.method == 'sobol' else 'trajectories'}; {s.success_share:.0%} of designs "
        "hopped). `failed` is 1 where a design fell, diverged or hopped too few times, so its indices say "
        "what makes designs fail; a metric's indices are conditional on success (from the sample blocks "
        "whose every design hopped). Largest first: " + "; ".join(lines) + "."
    )
    r.doc.figure(
        "what-matters",
        figures.global_sensitivity(s),
        ("First-order (S1) and total (ST) Sobol indices" if s.method == "sobol" else "Morris mu* and sigma")
        + " per output, failure first; bars are 95% bootstrap intervals. ST well above S1 means the "
        "parameter acts through interactions.",
        interactive.global_sensitivity(s),
    )
    if s.notes:
        r.doc.text("No indices for " + "; ".join(f"{name} ({why})" for name, why in s.notes.items()) + ".")


def _sensitivities(r: _Report) -> None:
    if r.a.sensitivity.empty:
        return
    r.doc.heading("Sensitivities")
    r.doc.figure(
        "sensitivity",
        figures.sensitivity(r.a.sensitivity),
        "Spearman rank correlation between each metric and each varied parameter (robust to the "
        "ruggedness of hop metrics), with the standardised regression coefficient of a linear fit on all "
        "varied parameters in brackets; over the designs with status ok, and for the time to fall and "
        "the tilt over every design (a design that ran to the end counts as lasting the whole run).",
        interactive.sensitivity(r.a.sensitivity),
    )


def _budget_figure(r: _Report, name: str, i: int, row: pd.Series, title: str) -> bool:
    """The energy-budget figure of re-simulated design i; False if it completed no whole hop."""
    hops = r.tr.hops[r.tr.hops["design"] == i]
    if not np.isfinite(hops["delta_energy_j"]).any():
        return False
    r.doc.figure(
        name,
        figures.energy_budget(hops, float(row.get("thesis_energy_estimate_j", np.nan)), title),
        "Per hop (touchdown to touchdown): the actuators' work in, each loss out, the net change of "
        "mechanical energy, and the residual of the balance (change minus work plus losses); the dashed "
        "line is the thesis's estimate ½ k x².",
    )
    return True


def _reference_section(r: _Report) -> None:
    if r.reference is None:
        return
    doc, ref = r.doc, r.reference
    doc.heading("The reference design")
    doc.text(_reference_sentence(r) + ".")
    shown = [
        c
        for c in (
            "status",
            "n_hops",
            "stance_time_s",
            "stroke_used_m",
            "actuator_work_per_stance_j",
            "energy_loss_per_hop_j",
            "energy_loss_damping_j",
            "energy_loss_contact_j",
            "energy_loss_stop_j",
            "energy_loss_friction_j",
            "energy_margin_j",
            "apex_first_m",
            "apex_last_m",
            "thesis_energy_estimate_j",
            *(cons.margin_name(k) for k in r.run.constraints),
        )
        if c in ref.index
    ]
    doc.table(pd.DataFrame({"quantity": shown, "value": [fmt(ref[c]) for c in shown]}))
    if not _budget_figure(
        r, "energy_budget_reference", r.reference_index, ref, r.titles[-1] + ": energy per hop"
    ):
        doc.text("The reference design completed no whole hop in the re-simulation: no energy budget.")


def _trajectories(r: _Report) -> None:
    if r.tr is None:
        return
    doc = r.doc
    doc.heading("Hop trajectories")
    doc.figure(
        "trajectories",
        figures.trajectories(
            r.tr.series,
            r.titles,
            "Hop trajectories of the top designs"
            + (" and the reference design" if r.reference is not None else "")
            + " (native MuJoCo, every timestep)",
        ),
        "Base height and foot clearance against time of the top designs"
        + (" and the reference design" if r.reference is not None else "")
        + ", re-simulated at every timestep in native MuJoCo with the sweep's controller (thesis figures "
        "7.3, 7.6, 7.10 and 7.13 show the same view of the thesis's models); shaded while the foot is on "
        "the ground.",
    )
    pairs = list(r.ran.iterrows())
    names = [f"#{i + 1}" for i in range(len(pairs))]
    if r.reference is not None and r.reference_source.startswith(("variant", "a row")):
        pairs.append((None, r.reference))
        names.append("reference")
    check = pd.DataFrame(
        [
            {"design": names[i], "metric": m, "sweep": row[m], "re-simulated": r.tr.metrics[m].iloc[i]}
            for i, (_, row) in enumerate(pairs)
            for m in CROSS_CHECK_METRICS
            if m in row.index
        ],
        columns=["design", "metric", "sweep", "re-simulated"],
    )
    if len(check):
        doc.text(
            f"The sweep's metrics ({r.run.manifest.get('engine', '?')} engine) beside the native "
            "re-simulation's, for the same designs:"
        )
        doc.table(check)


def _best_budget(r: _Report) -> None:
    if r.ran.empty:
        return
    doc, best = r.doc, r.ran.iloc[0]
    s0 = r.tr.series[r.tr.series["design"] == 0]
    doc.heading("Actuation and energy budget of the top design")
    doc.figure(
        "actuation",
        figures.actuation(s0, float(best.get("actuator_force_n", np.nan)), r.titles[0] + ": actuation"),
        "Spring compression, the actuators' commanded and actual extension (mean of the three) "
        "and their force, with the rated force of one actuator.",
    )
    if not _budget_figure(r, "energy_budget", 0, best, r.titles[0] + ": energy per hop"):
        doc.text("The top design completed no whole hop in the re-simulation: no energy budget.")


def _height_laws(r: _Report) -> None:
    """A min_energy run's top design under the ramp, the energy law and min_energy: battery energy per hop
    at the same apex (design.report.controllers)."""
    c, opts = r.settings.controller, r.settings.options
    if c.kind != "min_energy" or opts.mode != "vertical" or r.ran.empty:
        return
    table = controllers.compare(designs_of(r.ran.iloc[:1]), opts)
    doc = r.doc
    doc.heading("Three height laws on the top design")
    doc.text(
        "The top design re-simulated in native MuJoCo for the run's duration under the ramp (the whole "
        "stroke at rated speed each stance), the energy law and min_energy (the thesis's minimum-energy "
        "stance profile, chapter 4.1), the last two aimed at the apex the ramp reaches (the ramp has no "
        "target). Battery energy per hop is the run's steady mean and, at the common apex (the middle of "
        "the apexes all three runs' hops pass through), interpolated along each run's own hops; a run "
        "that climbs faster also banks more energy per hop (energy_margin_j). The min_energy profile's "
        "shares of stance time outside the stroke and faster than the rated speed say how much of the "
        "thesis's profile the screws could play. The common apex is empty where the runs' hops share no "
        "apex (a law that cannot reach the ramp's apex)."
    )
    doc.table(table.drop(columns=["design"]))


def _pitch_problem(r: _Report) -> None:
    """The thesis's ½ k x² against the simulation: for a vertical run with actuation, where designs ran."""
    rows = r.rows
    ok = rows[rows["status"] == cons.RowStatus.OK]
    applies = (
        r.settings.options.mode == "vertical"
        and r.settings.controller.kind != "none"
        and np.isfinite(ok["actuator_work_per_stance_j"]).any()
    )
    if not applies:
        return
    doc = r.doc
    doc.heading("The pitch problem")
    bars = {}
    if r.reference is not None:
        bars["reference design"] = r.reference
    if not r.ran.empty:
        bars["top design (#1)"] = r.ran.iloc[0]
    doc.figure(
        "pitch_problem",
        figures.pitch_problem(rows, bars, r.reference),
        "The thesis's estimate of the actuator's energy per stance, ½ k x² with x the rated speed "
        "times π√(M/k) (6.2), against the work the actuators do per stance in simulation and the "
        "energy lost per hop, over the designs with status ok. Above the dashed line the thesis "
        "underestimates the work; a design sustains hopping where its work exceeds its loss.",
    )
    ratio = (ok["actuator_work_per_stance_j"] / ok["thesis_energy_estimate_j"])[
        ok["thesis_energy_estimate_j"] > 0
    ]
    ratio = ratio.replace([np.inf, -np.inf], np.nan).dropna()
    if len(ratio):
        doc.text(
            f"Simulated work per stance over the thesis's estimate: median {ratio.median():.3g}, "
            f"range {ratio.min():.3g} to {ratio.max():.3g} over the {len(ratio)} designs with status ok "
            f"(at least {cons.MIN_HOPS} hops)."
        )


def _bode(r: _Report) -> None:
    if not r.settings.report.bode:
        return
    r.doc.heading("Thesis transfer function (7.8)")
    r.doc.figure(
        "bode",
        figures.bode(),
        "Bode plot of H(s) = 1/(M s² + c s + k) with the thesis's M = 50 kg, c = 500 N s/m, "
        "k = 1000 N/m (its figure 7.7): -60 dB (1/k) at low frequency, real poles at -2.76 and "
        "-7.24 rad/s (damping ratio 1.118, so no resonance peak).",
    )


def _provenance(r: _Report) -> None:
    doc, run = r.doc, r.run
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
