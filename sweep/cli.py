"""The `hopsweep` command line: run, optimise, check and mjcf here; report and validate commands register
themselves.

Only typer and the standard library are imported at the top: JAX, MuJoCo and pandas take seconds to import,
so each command imports what it needs when it runs, and `hopsweep --help` answers at once.
"""

from __future__ import annotations

import functools
import os
import shlex
import sys
from pathlib import Path
from typing import Annotated

import typer
import typer.core

from sweep import cli_report, cli_validate, signals

EXIT_FAILED = 1
"""Exit status after an OS error mid-run (a full disk, a read-only folder): finished chunks are kept."""
EXIT_USAGE = 2
"""Exit status for a bad config, design or run folder, or a run folder in use (as for a usage error)."""
EXIT_INTERRUPTED = 130
"""Exit status after SIGINT (128 + 2, the shell convention)."""
EXIT_TERMINATED = 143
"""Exit status after SIGTERM (128 + 15): handled as SIGINT is, the manifest says `interrupted`."""
ONE_HOUR_S = 3600.0
"""`check` warns when the estimated run time is above this."""

EPILOG = (
    "Exit status: 0 done; 1 an OS error mid-run (full disk, read-only folder; finished chunks are kept); "
    "2 bad input, or a run folder in use or not this run's; 130 interrupted by SIGINT (^C), 143 by SIGTERM "
    "(finished chunks are kept, `--resume` finishes the run)."
)


def _plain_flags() -> None:
    """Help without typer's `<bool>` type label on plain flags (--resume, --help) and without braces
    around required arguments (`CONFIG`, as `--help` shows it, not `{CONFIG}`)."""
    option, argument = typer.core.TyperOption, typer.core.TyperArgument
    if not getattr(option, "_hopsweep_plain", False) and hasattr(option, "display_type_rich"):
        shown = option.display_type_rich

        def display_type_rich(self, ctx):
            return None if self.is_flag and self.metavar is None else shown(self, ctx)

        option.display_type_rich = display_type_rich
        option._hopsweep_plain = True
    if not getattr(argument, "_hopsweep_plain", False) and hasattr(argument, "_usage_display_name"):
        usage = argument._usage_display_name

        def _usage_display_name(self):
            name = usage(self)
            return name[1:-1] if name.startswith("{") and name.endswith("}") else name

        argument._usage_display_name = _usage_display_name
        argument._hopsweep_plain = True


_plain_flags()

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode="markdown",  # paragraphs reflow (the docstrings' line breaks are not the terminal's)
    help="Design sweeps of a one-legged tripod hopping robot in MuJoCo MJX.",
    epilog=EPILOG,
)


def _user_error_types() -> tuple[type[Exception], ...]:
    from mjx_model.params import DesignError
    from results.constraints import ConstraintError
    from results.dataset import RunFolderError
    from sweep.cluster import ClusterError
    from sweep.config import ConfigError

    return ConfigError, DesignError, RunFolderError, ConstraintError, ClusterError


def user_errors(fn):
    """Turn config, design and run-folder errors into a message on stderr and exit status 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as e:
            if not isinstance(e, _user_error_types()):
                raise
            typer.echo(f"error: {e}", err=True)
            raise typer.Exit(EXIT_USAGE) from None

    return wrapper


def interruptible(fn):
    """SIGINT and SIGTERM handled by sweep.signals for the whole command (from its first import on: a ^C
    that lands in an import or a compile and is swallowed there is still acted on at the next chunk)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with signals.handling():
            try:
                return fn(*args, **kwargs)
            except KeyboardInterrupt:
                signals.stopping()
                typer.echo("interrupt: stopped before the run began (nothing was written)", err=True)
                raise typer.Exit(signals.exit_status()) from None

    return wrapper


ConfigArg = Annotated[
    Path, typer.Argument(metavar="CONFIG", help="The sweep config (YAML).", show_default=False)
]


def _command(*words: object) -> str:
    """The command line a refused process is shown for this one."""
    return shlex.join(["hopsweep", *map(str, words)])


def _interrupted(out: Path, again: str) -> typer.Exit:
    """The message after SIGINT or SIGTERM, and the exit to raise (130 or 143)."""
    from results import dataset

    signals.stopping()  # a further ^C now changes nothing: the message and the exit run through
    try:
        done = f"{len(dataset.finished_chunks(out))} chunks written"
    except Exception:
        done = "finished chunks kept"
    name = "SIGTERM" if signals.received() == signals.signal.SIGTERM else "interrupt"
    typer.echo(f"{name}: stopped; {done} in {out}; `{again}` finishes the run", err=True)
    return typer.Exit(signals.exit_status())


def _os_failure(e: OSError, out: Path, again: str) -> typer.Exit:
    """One message for an OS error mid-run (no traceback), and the exit to raise (1)."""
    from results import dataset

    what = e.strerror or str(e) or type(e).__name__
    where = f" ({e.filename})" if e.filename else ""
    lines = [f"error: the run stopped: {what}{where} [{type(e).__name__}, errno {e.errno}]"]
    try:
        n = len(dataset.finished_chunks(out))
        lines.append(f"  {n} finished chunk{' is' if n == 1 else 's are'} kept in {out}")
    except Exception:
        pass
    lines += [f"  {note}" for note in getattr(e, "__notes__", [])]
    lines.append(f"  fix that (free space, permissions), then `{again}` finishes the run")
    typer.echo("\n".join(lines), err=True)
    return typer.Exit(EXIT_FAILED)


def _run_flags(resume: bool, overwrite: bool, output: Path | None) -> list[str]:
    flags = ["--resume"] if resume else []
    flags += ["--overwrite"] if overwrite else []
    return flags + (["--output", str(output)] if output else [])


@app.command(epilog=EPILOG)
@user_errors
@interruptible
def run(
    config_path: ConfigArg,
    resume: Annotated[
        bool, typer.Option("--resume", help="Skip the chunks already written and finish the run.")
    ] = False,
    output: Annotated[
        Path | None,
        typer.Option("--output", metavar="RUN_DIR", help="The run folder (default: the config's output)."),
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace a run already in the folder.")
    ] = False,
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers",
            min=1,
            metavar="N",
            help="Run the chunks on a local Dask cluster of N worker processes (overrides cluster:).",
        ),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            metavar="ADDRESS",
            help="Run the chunks on the Dask cluster of this scheduler, e.g. tcp://head:8786 (overrides "
            "cluster:).",
        ),
    ] = None,
) -> None:
    """Simulate every variant of CONFIG into a parquet run folder, then print a short summary.

    One process at a time writes a run folder: another run, resume or overwrite of it is refused (exit 2)
    while it runs. ^C or SIGTERM stops it soon, keeping the finished chunks; --resume finishes it, with or
    without a cluster.
    """
    from sweep import config

    cfg = config.load(config_path)
    plan = _cluster_plan(cfg, workers, scheduler)
    from mjx_model import runtime
    from sweep import progress, runner

    runtime.configure(quiet=True)
    from sweep import assemble

    warning = _timestep_warning(assemble.design_space(cfg), cfg.engine_options())
    if warning:
        typer.echo(warning, err=True)
    out = output or cfg.output_dir()
    again = _command("run", config_path, "--resume", *(["--output", output] if output else []))
    try:
        result = runner.run(
            cfg,
            output=output,
            resume=resume,
            overwrite=overwrite,
            progress=progress.for_stream(sys.stderr),
            command=_command("run", config_path, *_run_flags(resume, overwrite, output)),
            cluster=plan,
        )
    except KeyboardInterrupt:
        raise _interrupted(out, again) from None
    except OSError as e:
        raise _os_failure(e, out, again) from None
    try:
        _summarise(result, cfg)
    except KeyboardInterrupt:
        signals.stopping()
        typer.echo(
            f"interrupt: the run is finished; `hopsweep analyse {result.output}` summarises it", err=True
        )
        raise typer.Exit(signals.exit_status()) from None


def _cluster_plan(cfg, workers: int | None, scheduler: str | None):
    """Where the chunks run: --workers or --scheduler (checked as cluster: would be), else cfg.cluster."""
    from pydantic import ValidationError

    from sweep import cluster
    from sweep.config import ConfigError

    if workers is not None and scheduler is not None:
        raise ConfigError(["--workers and --scheduler: give one of them (a local cluster, or an existing)"])
    if scheduler is not None:
        try:
            cluster.ClusterSpec(scheduler=scheduler)
        except ValidationError as e:
            raise ConfigError([f"--scheduler {scheduler}: {e.errors()[0]['msg']}"]) from None
    return cluster.plan(cfg.cluster, workers, scheduler)


def _summarise(result, cfg) -> None:
    """The end-of-run summary on stdout, and the feasible set, Pareto front and best designs in _search/.

    It reads every row (sweep.estimate counts that memory: END_READ_B_PER_ROW).
    """
    from results import constraints as cons
    from results import dataset, search_files

    df = dataset.read_run(result.output)
    typer.echo(
        f"{result.output}: {len(df)} rows ({result.chunks_run} chunks run, "
        f"{result.chunks_skipped} already written)"
    )
    summary = cons.summarise(df, cfg.constraint_list(), cfg.objective_list())
    typer.echo(cons.format_summary(summary))
    written = search_files.write(result.output, df, cfg.objective_list(), summary)
    typer.echo(f"feasible set, Pareto front and best designs: {written['best'].parent}/")


@app.command(epilog=EPILOG)
@user_errors
@interruptible
def optimise(
    config_path: ConfigArg,
    output: Annotated[
        Path | None,
        typer.Option(
            "--output", metavar="RUN_DIR", help="The folder for _optimise/ (default: the config's output)."
        ),
    ] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue the search already in the folder.")
    ] = False,
    starts: Annotated[
        int | None, typer.Option("--starts", min=1, metavar="N", help="Override optimise.starts.")
    ] = None,
    steps: Annotated[
        int | None, typer.Option("--steps", min=1, metavar="N", help="Override optimise.steps.")
    ] = None,
) -> None:
    """Search CONFIG's `optimise.parameters` (optimise.method on optimise.engine); re-check the answers
    with the config's engine."""
    from sweep import config

    cfg = config.load(config_path)
    from design.search import optimise as opt
    from mjx_model import runtime
    from sweep import progress, runner

    if cfg.optimise is not None and (starts or steps):
        changes = {k: v for k, v in (("starts", starts), ("steps", steps)) if v}
        cfg = cfg.model_copy(update={"optimise": cfg.optimise.model_copy(update=changes)})
    runtime.configure(quiet=True)
    out = output or cfg.output_dir()
    again = _command("optimise", config_path, "--resume", *(["--output", output] if output else []))
    flags = _run_flags(resume, False, output)
    flags += [*(["--starts", str(starts)] if starts else []), *(["--steps", str(steps)] if steps else [])]
    try:
        outcome = runner.optimise(
            cfg,
            output=output,
            resume=resume,
            progress=progress.for_stream(sys.stderr),
            command=_command("optimise", config_path, *flags),
        )
    except KeyboardInterrupt:
        raise _interrupted(out / opt.FOLDER, again) from None
    except OSError as e:
        raise _os_failure(e, out / opt.FOLDER, again) from None
    typer.echo(f"{outcome.output / opt.FOLDER}: history and re-checked designs")
    typer.echo(opt.format_outcome(outcome))
    warning = coarse_answer_warning(outcome.designs)
    if warning:
        typer.echo(warning, err=True)


def coarse_answer_warning(designs) -> str | None:
    """A warning when re-checked designs are too stiff for their step (`timestep_too_coarse`): a light
    design the search reached may be the coarse step's answer, not the robot's."""
    from mjx_model.timestep import MAX_RATE_DT

    if "timestep_too_coarse" not in designs or not designs["timestep_too_coarse"].astype(bool).any():
        return None
    coarse = designs[designs["timestep_too_coarse"].astype(bool)]
    steps = ", ".join(f"{t:g}" for t in sorted(set(coarse["timestep_s"])))
    return (
        f"warning: {len(coarse)} of {len(designs)} re-checked designs are too stiff for the step they ran at "
        f"(timestep_s {steps}; stiffest_mode_dt_ratio up to {coarse['stiffest_mode_dt_ratio'].max():.2f}, "
        f"above {MAX_RATE_DT}; their rows say timestep_too_coarse): their verdicts may be the coarse step's, "
        "not the robot's; optimise again with a finer timestep_s or timestep_s: auto"
    )


def _folder_line(out: Path, n_chunks: int, config_hash: str) -> str:
    """`output: DIR` and what is there already (chunks written, another config's run, a holder)."""
    from results import dataset, lock
    from results.dataset import RunFolderError

    notes = []
    holder = lock.holder(out)
    if holder is not None:
        notes.append(f"in use by {lock.describe(holder)}: `run` is refused until it ends")
    try:
        written = len(dataset.finished_chunks(out))
        if written:
            notes.append(f"{written} of {n_chunks} chunks already written")
        if (out / dataset.MANIFEST_NAME).exists():
            stored = dataset.read_manifest(out).get("config_hash")
            if stored != config_hash:
                notes.append("it holds a run of another config: `run --resume` would refuse it")
    except RunFolderError as e:
        notes.append(f"not resumable: {e}")
    return f"output: {out}" + (f" ({'; '.join(notes)})" if notes else "")


@app.command(epilog=EPILOG)
@user_errors
def check(config_path: ConfigArg) -> None:
    """Validate CONFIG and print its variants, chunks and a rough memory and run-time estimate.

    Nothing is simulated. A run of more than an hour is flagged with a warning; the output folder is
    checked (a file there, or a parent that cannot be written, exits with status 2).
    """
    from sweep import config

    cfg = config.load(config_path)
    from results.dataset import RunFolderError
    from results.lock import folder_problem
    from sweep import assemble, estimate

    out = cfg.output_dir()
    problem = folder_problem(out)
    if problem:
        raise RunFolderError(problem)
    sp, est = estimate.for_config(cfg)
    sc = assemble.scenarios(cfg)
    n_scenarios = sc.n if sc is not None else 1
    last = sp.n_variants - (sp.n_chunks - 1) * sp.chunk_size
    hours = est.run_s / 3600
    lines = [
        f"config: {config_path} (name {cfg.name}, engine {cfg.engine}, mode {cfg.mode})",
        f"variants: {sp.n_variants}"
        + (
            f" ({sp.n_variants // sp.n_samples} grid points x {sp.n_samples} samples)"
            if sp.n_samples > 1
            else ""
        ),
        f"chunks: {sp.n_chunks} of {sp.chunk_size} variants"
        + (f" (the last holds {last}, padded to {sp.chunk_size})" if last != sp.chunk_size else ""),
        *(
            [
                f"scenarios: {n_scenarios} per design (the nominal and {n_scenarios - 1} more): "
                f"{sp.n_variants * n_scenarios} simulations"
            ]
            if sc is not None
            else []
        ),
        f"steps per variant: {cfg.engine_options().n_steps} ({cfg.duration_s:g} s at {cfg.step_s:g} s"
        + (", more where the auto step is finer)" if cfg.timestep_s == "auto" else ")"),
        f"estimated memory: {est.memory_bytes / 2**30:.2f} GiB peak ({est.memory_basis}); parquet at most "
        f"{est.disk_bytes / 2**20:.1f} MiB",
        f"estimated run time: {_duration(est.run_s)} with an empty compile cache, "
        f"{_duration(est.run_cached_s)} when it holds this run's compiled functions (a second run)"
        if est.run_cached_s != est.run_s
        else f"estimated run time: {_duration(est.run_s)} (the {cfg.engine} engine compiles nothing)",
        f"  ({est.basis})",
        f"  compile cache: {_cache_line()}",
        _folder_line(out, sp.n_chunks, cfg.config_hash()),
        _timestep_line(sp, cfg.engine_options()),
        f"chunks run on: {_cluster_plan(cfg, None, None).describe()} (run --workers N or --scheduler "
        f"ADDRESS to change)",
    ]
    typer.echo("\n".join(lines))
    warning = _timestep_warning(sp, cfg.engine_options())
    if warning:
        typer.echo(warning, err=True)
    if est.run_s >= ONE_HOUR_S:
        typer.echo(
            f"warning: the run would take about {hours:.1f} hours here: fewer variants, a shorter "
            f"duration_s or a longer timestep_s shorten it (it can be stopped and resumed chunk by chunk)",
            err=True,
        )


def _duration(seconds: float) -> str:
    """`40 s (0.7 min)`, or in hours from an hour up: `7.0 h (25200 s)`."""
    if seconds >= ONE_HOUR_S:
        return f"{seconds / 3600:.1f} h ({seconds:.0f} s)"
    return f"{seconds:.0f} s ({seconds / 60:.1f} min)"


def _cache_line() -> str:
    """Where the compile cache is (mjx_model.runtime.cache_dir) and how many compiled functions it holds."""
    from mjx_model.runtime import CACHE_DIR_ENV, cache_dir

    folder = cache_dir()
    if folder is None:
        return f"off ({CACHE_DIR_ENV}=off): every run compiles"
    held = sum(1 for p in folder.iterdir() if p.is_file()) if folder.is_dir() else 0
    return f"{folder} ({held} compiled function{'s' if held != 1 else ''} held, of any config)"


def _step_scan(sp, options):
    """Per real row of the space: (its step, fastest model rate x that step, the step that resolves it)."""
    import numpy as np

    from mjx_model import timestep
    from mjx_model.mjcf import timestep_ratio

    parts = []
    for c in map(sp.chunk, range(sp.n_chunks)):
        steps = timestep.timesteps_s(c.designs, options)[: c.n_rows]
        rows = type(c.designs)(**{k: v[: c.n_rows] for k, v in c.designs.columns().items()})
        ratio = np.atleast_1d(timestep_ratio(rows, steps))
        parts.append((steps, ratio, timestep.resolving_timestep_s(rows, steps)))
    return tuple(np.concatenate(p) for p in zip(*parts, strict=True))


def _timestep_warning(sp, options) -> str | None:
    """A warning naming timestep_s when some designs are too stiff for their step, and the step they need."""
    from mjx_model.timestep import MAX_RATE_DT

    steps, ratio, needed = _step_scan(sp, options)
    coarse = ratio > MAX_RATE_DT
    if not coarse.any():
        return None
    what = "auto (the ladder's finest step)" if options.auto_timestep else f"{options.timestep_s:g}"
    return (
        f"warning: timestep_s = {what} is too coarse for {int(coarse.sum())} of {sp.n_variants} designs "
        f"(fastest model rate x timestep above {MAX_RATE_DT}, column stiffest_mode_dt_ratio): they need "
        f"timestep_s <= {needed[coarse].min():.3g}"
        + ("" if options.auto_timestep else " (or timestep_s: auto)")
        + "; they may diverge or their energy books drift, and their rows say timestep_too_coarse"
    )


def _timestep_line(sp, options) -> str:
    """The steps the run takes (under auto, how many designs at each) and how many are too stiff for it."""
    import numpy as np

    from mjx_model.timestep import MAX_RATE_DT

    steps, ratio, needed = _step_scan(sp, options)
    coarse = ratio > MAX_RATE_DT
    line = ""
    if options.auto_timestep:
        values, counts = np.unique(steps, return_counts=True)
        each = ", ".join(f"{c} at {v:.3g} s" for v, c in zip(values[::-1], counts[::-1], strict=True))
        line = f"timestep_s: auto ({each}); "
    advice = (
        f"; {int(coarse.sum())} variants above {MAX_RATE_DT}: timestep_s <= {needed[coarse].min():.3g} "
        "resolves them"
        if coarse.any()
        else ""
    )
    return f"{line}fastest model rate x timestep: at most {ratio.max():.2f}{advice}"


def parse_sets(pairs: list[str]) -> dict[str, str]:
    """--set values: each KEY=VALUE or a comma list KEY=VALUE,KEY=VALUE (as simulate's --design takes)."""
    from mjx_model.params import Design
    from sweep.config import ConfigError

    allowed = ("actuator", *Design.field_names())
    out = {}
    for pair in (p.strip() for arg in pairs for p in arg.split(",") if p.strip()):
        key, sep, value = pair.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or key not in allowed:
            raise ConfigError(
                [f"--set {pair}: expected KEY=VALUE[,KEY=VALUE...] with KEY one of {', '.join(allowed)}"]
            )
        if key in out:
            raise ConfigError([f"--set {pair}: {key} is given twice; give each key once"])
        out[key] = value
    return out


def _float(key: str, value: str) -> float:
    from sweep.config import ConfigError

    try:
        return float(value)
    except ValueError:
        raise ConfigError([f"--set {key}={value}: {key} takes a number"]) from None


@app.command()
@user_errors
def mjcf(
    out: Annotated[
        Path, typer.Option("--out", metavar="FILE", help="The MJCF file to write.", show_default=False)
    ],
    config_path: Annotated[
        Path | None,
        typer.Argument(metavar="CONFIG", help="A sweep config (optional).", show_default=False),
    ] = None,
    variant: Annotated[
        int, typer.Option("--variant", metavar="N", help="The row of the config's design space.")
    ] = 0,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            metavar="KEY=VALUE[,...]",
            help="A design field or the actuator, e.g. --set lead_m=0.01,body_mass_kg=4; repeatable.",
        ),
    ] = None,
    mode: Annotated[
        str | None, typer.Option("--mode", metavar="MODE", help="vertical or 3d (default: the config's).")
    ] = None,
    timestep_s: Annotated[
        float | None,
        typer.Option(
            "--timestep-s", metavar="SECONDS", help="The simulation timestep (default: the config's)."
        ),
    ] = None,
) -> None:
    """Write the MJCF of one design (a config's variant and/or --set values) for `python -m mujoco.viewer`."""
    from mjx_model import timestep
    from mjx_model.contract import EngineOptions
    from mjx_model.mjcf import MODES, build_xml
    from mjx_model.params import Design
    from sweep import assemble, config
    from sweep.config import ConfigError

    sets = parse_sets(set_ or [])
    actuator = sets.pop("actuator", None)
    fields = {k: _float(k, v) for k, v in sets.items()}
    if config_path is not None:
        cfg = config.load(config_path)
        if actuator is not None:
            raise ConfigError([f"--set actuator={actuator}: with a config, set the actuator in the config"])
        sp = assemble.design_space(cfg)
        if not 0 <= variant < sp.n_variants:
            raise ConfigError([f"--variant {variant}: allowed 0 to {sp.n_variants - 1}"])
        cols, _ = sp.rows([variant])
        design = Design.from_columns(cols, 1).row(0).replace(**fields).validated()
        mode, options = mode or cfg.mode, cfg.engine_options()
        actuator_model = cfg.actuator_model if mode == cfg.mode else None
    else:
        design = Design.from_catalogue(actuator, **fields) if actuator else Design(**fields).validated()
        options = EngineOptions(auto_timestep=True)
        actuator_model = None
    if timestep_s is None:  # the step the design runs at (under auto, its own step of the ladder)
        timestep_s = float(timestep.timesteps_s(Design.stack([design]), options)[0])
    mode = mode or "vertical"
    # Without a config, the configs' default: the DC motor.
    actuator_model = actuator_model or "dc_motor"
    if mode not in MODES:
        raise ConfigError([f"--mode {mode}: allowed {', '.join(MODES)}"])
    if not 0 < timestep_s <= 0.005:
        raise ConfigError([f"--timestep-s {timestep_s}: allowed 0 < timestep_s <= 0.005"])
    xml = build_xml(design, mode, timestep_s, actuator_model)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(xml)
    except OSError as e:
        raise ConfigError([f"--out {out}: cannot write it: {e.strerror or e}"]) from None
    typer.echo(f"wrote {out}; view it with: python -m mujoco.viewer --mjcf {out}")


cli_report.register(app)
cli_validate.register(app)


def main() -> None:
    """Console-script entry point.

    After an interrupt the process ends with os._exit once the manifest and the message are written:
    interpreter teardown with XLA's compile threads still running is what crashed (exit 139) when ^C
    landed in a compile.
    """
    try:
        app(prog_name="hopsweep")
    except SystemExit as e:
        if e.code in (EXIT_INTERRUPTED, EXIT_TERMINATED):
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(e.code)
        raise
