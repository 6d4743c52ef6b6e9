"""The `hopsweep` command line: run, optimise, check and mjcf here; report and validate commands register
themselves.

Only typer and the standard library are imported at the top: JAX, MuJoCo and pandas take seconds to import,
so each command imports what it needs when it runs, and `hopsweep --help` answers at once.
"""

from __future__ import annotations

import atexit
import functools
import os
import shlex
import sys
import threading
import warnings
from pathlib import Path
from typing import Annotated, NoReturn

import typer

from sweep import cli_cache, cli_export, cli_help, cli_report, cli_validate, signals
from sweep.cli_errors import UsageError, user_errors

EXIT_FAILED = 1
"""Exit status after an OS error mid-run (a full disk, a read-only folder) or a cluster lost mid-run:
finished chunks are kept."""
EXIT_INTERRUPTED = 130
"""Exit status after SIGINT (128 + 2, the shell convention)."""
EXIT_TERMINATED = 143
"""Exit status after SIGTERM (128 + 15): handled as SIGINT is, the manifest says `interrupted`."""
ONE_HOUR_S = 3600.0
"""`check` warns when the estimated run time is above this."""

EPILOG = (
    "Exit status: 0 done; 1 an OS error or a lost cluster mid-run (full disk, read-only folder, a dead "
    "scheduler; finished chunks are kept); "
    "2 bad input, or a run folder in use or not this run's; 130 interrupted by SIGINT (^C), 143 by SIGTERM "
    "(finished chunks are kept, `--resume` finishes the run)."
)


app = typer.Typer(
    cls=cli_help.Group,
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode="markdown",  # paragraphs reflow (the docstrings' line breaks are not the terminal's)
    help="Design sweeps of a one-legged tripod hopping robot in MuJoCo MJX.",
    epilog=EPILOG,
)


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


WorkersOpt = Annotated[
    int | None,
    typer.Option(
        "--workers",
        min=1,
        metavar="N",
        help="Run the chunks on a local Dask cluster of N worker processes (overrides cluster:).",
    ),
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        metavar="ADDRESS",
        help="Run the chunks on the Dask cluster of this scheduler, e.g. tcp://head:8786 (overrides "
        "cluster:).",
    ),
]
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
    from results import write_failure

    typer.echo(write_failure.message(e, out, again), err=True)
    return typer.Exit(EXIT_FAILED)


def _cluster_lost(e: Exception, out: Path, again: str) -> typer.Exit:
    """One message for a cluster lost mid-run: what was lost, what is kept, the resume; the exit (1)."""
    from results import write_failure

    lines = [f"error: the run stopped: {e}", *write_failure.kept(out, e)]
    lines.append(
        f"  `{again}` finishes the run here (or add --scheduler ADDRESS or --workers N for a new cluster)"
    )
    typer.echo("\n".join(lines), err=True)
    return typer.Exit(EXIT_FAILED)


def _run_flags(resume: bool, overwrite: bool, output: Path | None) -> list[str]:
    flags = ["--resume"] if resume else []
    flags += ["--overwrite"] if overwrite else []
    return flags + (["--output", str(output)] if output else [])


@app.command(cls=cli_help.Command, epilog=EPILOG)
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
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
) -> None:
    """Simulate every variant of CONFIG into a parquet run folder, then print a short summary.

    One process at a time writes a run folder: another run, resume or overwrite of it is refused (exit 2)
    while it runs. ^C or SIGTERM stops it soon, keeping the finished chunks; --resume finishes it, with or
    without a cluster.
    """
    from sweep import config

    cfg = config.load(config_path)
    where = _cluster_plan(cfg, workers, scheduler)
    from mjx_model import runtime
    from sweep import cluster, plan, progress, runner, stepscan

    runtime.configure(quiet=True)
    the_plan = plan.build(cfg)
    for warning in config.no_effect_warnings(cfg):
        typer.echo(warning, err=True)
    warning = stepscan.warning(stepscan.scan(the_plan.space, the_plan.options))
    if warning:
        typer.echo(warning, err=True)
    out = output or the_plan.output
    again = _command("run", config_path, "--resume", *(["--output", output] if output else []))
    try:
        result = runner.run(
            the_plan,
            output=output,
            resume=resume,
            overwrite=overwrite,
            progress=progress.for_stream(sys.stderr),
            command=_command("run", config_path, *_run_flags(resume, overwrite, output)),
            cluster=where,
        )
    except KeyboardInterrupt:
        raise _interrupted(out, again) from None
    except OSError as e:
        raise _os_failure(e, out, again) from None
    except cluster.ClusterLost as e:
        raise _cluster_lost(e, out, again) from None
    try:
        _print_summary(result, the_plan)
    except OSError as e:  # the rows are all written: a resume replays them and writes the summary
        raise _os_failure(e, out, again) from None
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

    if workers is not None and scheduler is not None:
        raise UsageError("--workers and --scheduler: give one of them (a local cluster, or an existing)")
    if scheduler is not None:
        try:
            cluster.ClusterSpec(scheduler=scheduler)
        except ValidationError as e:
            raise UsageError(f"--scheduler {scheduler}: {e.errors()[0]['msg']}") from None
    return cluster.plan(cfg.cluster, workers, scheduler)


def _print_summary(result, plan) -> None:
    """The end-of-run summary on stdout (sweep.summary, which also writes the run's _search/ files)."""
    from sweep import summary

    done = summary.summarise(result, plan)
    typer.echo(
        f"{result.output}: {done.n_rows} rows ({result.chunks_run} chunks run, "
        f"{result.chunks_skipped} already written)"
    )
    typer.echo(done.format())
    typer.echo(f"feasible set, Pareto front and best designs: {done.search_dir}/")


@app.command(cls=cli_help.Command, epilog=EPILOG)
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
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
) -> None:
    """Search CONFIG's `optimise.parameters` (optimise.method on optimise.engine); re-check the answers
    with the config's engine.

    On a cluster (--workers, --scheduler or cluster:) every batch of the search is split over the
    workers, with the answer of one process.
    """
    from sweep import config

    cfg = config.load(config_path)
    where = _cluster_plan(cfg, workers, scheduler)
    from design.search import optimise as opt
    from mjx_model import runtime
    from sweep import cluster, plan, progress, runner
    from sweep.stepscan import coarse_answer_warning

    if cfg.optimise is not None and (starts or steps):
        changes = {k: v for k, v in (("starts", starts), ("steps", steps)) if v}
        cfg = cfg.model_copy(update={"optimise": cfg.optimise.model_copy(update=changes)})
    runtime.configure(quiet=True)
    the_plan = plan.build_optimise(cfg)
    out = output or the_plan.output
    again = _command("optimise", config_path, "--resume", *(["--output", output] if output else []))
    flags = _run_flags(resume, False, output)
    flags += [*(["--starts", str(starts)] if starts else []), *(["--steps", str(steps)] if steps else [])]
    try:
        outcome = runner.optimise(
            the_plan,
            output=output,
            resume=resume,
            progress=progress.for_stream(sys.stderr),
            command=_command("optimise", config_path, *flags),
            cluster=where,
        )
    except KeyboardInterrupt:
        raise _interrupted(out / opt.FOLDER, again) from None
    except OSError as e:
        raise _os_failure(e, out / opt.FOLDER, again) from None
    except cluster.ClusterLost as e:
        raise _cluster_lost(e, out / opt.FOLDER, again) from None
    typer.echo(f"{outcome.output / opt.FOLDER}: history and re-checked designs")
    typer.echo(opt.format_outcome(outcome))
    warning = coarse_answer_warning(outcome.designs)
    if warning:
        typer.echo(warning, err=True)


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


@app.command(cls=cli_help.Command, epilog=EPILOG)
@user_errors
def check(config_path: ConfigArg) -> None:
    """Validate CONFIG and print its variants, chunks and a rough memory and run-time estimate.

    Nothing is simulated. Every refusal `run` and `optimise` would make is made here (exit status 2, one
    line per problem naming its key and line): the design space and its scenarios, the optimise problem,
    the cluster plan (nothing is contacted) and the output folder (made and removed again). A run of more
    than an hour is flagged with a warning.
    """
    from sweep import config

    cfg = config.load(config_path)
    from sweep import assemble, estimate, preflight, stepscan

    out = cfg.output_dir()
    preflight.check(cfg)
    sp, est = estimate.for_config(cfg)
    scan = stepscan.scan(sp, cfg.engine_options())
    sc = assemble.scenarios(cfg)
    n_scenarios = sc.n if sc is not None else 1
    last = sp.n_variants - (sp.n_chunks - 1) * sp.chunk_size
    hours = est.run_s / 3600
    lines = [
        f"config: {config_path} (name {cfg.name}, engine {cfg.engine}, mode {cfg.mode})",
        f"variants: {sp.n_variants}{sp.size_note()}",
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
        stepscan.line(scan),
        f"chunks run on: {_cluster_plan(cfg, None, None).describe()} (run --workers N or --scheduler "
        f"ADDRESS to change)",
    ]
    typer.echo("\n".join(lines))
    for warning in config.no_effect_warnings(cfg):
        typer.echo(warning, err=True)
    warning = stepscan.warning(scan)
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
    """Where the compile cache is (mjx_model.runtime.cache_dir), how many compiled functions it holds and
    its size against its cap (`hopsweep cache` shows more)."""
    from sweep import cache

    c = cache.info()
    if c.folder is None:
        return cache.describe(c).removeprefix("compile cache: ")
    return (
        f"{c.folder} ({c.compiled} compiled function{'s' if c.compiled != 1 else ''} held, of any config; "
        f"{c.size_bytes / 2**20:.0f} of {c.max_bytes / 2**20:.0f} MiB)"
    )


@app.command(cls=cli_help.Command)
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
    import dataclasses

    from design.search import keyvalue
    from mjx_model import timestep
    from mjx_model.contract import MAX_TIMESTEP_S, EngineOptions
    from mjx_model.mjcf import MODES, build_xml
    from mjx_model.motor import DEFAULT_ACTUATOR_MODEL
    from mjx_model.params import Design
    from sweep import assemble, config

    fields = keyvalue.design_values(set_ or [], "--set")
    actuator = fields.pop("actuator", None)
    if config_path is not None:
        cfg = config.load(config_path)
        if actuator is not None:
            raise UsageError(f"--set actuator={actuator}: with a config, set the actuator in the config")
        sp = assemble.design_space(cfg)
        if not 0 <= variant < sp.n_variants:
            raise UsageError(f"--variant {variant}: allowed 0 to {sp.n_variants - 1}")
        cols, _ = sp.rows([variant])
        design = Design.from_columns(cols, 1).row(0).replace(**fields).validated()
        mode, options = mode or cfg.mode, cfg.engine_options()
        actuator_model = cfg.actuator_model if mode == cfg.mode else None
    else:
        design = Design.from_catalogue(actuator, **fields) if actuator else Design(**fields).validated()
        options = EngineOptions(auto_timestep=True)
        actuator_model = None
    mode = mode or EngineOptions().mode
    if mode not in MODES:
        raise UsageError(f"--mode {mode}: allowed {', '.join(MODES)}")
    if timestep_s is None:  # the step the design runs at (under auto, its own step of the mode's ladder)
        options = dataclasses.replace(options, mode=mode)
        timestep_s = float(timestep.timesteps_s(Design.stack([design]), options)[0])
    actuator_model = actuator_model or DEFAULT_ACTUATOR_MODEL[mode]  # without a config, the configs' default
    if not 0 < timestep_s <= MAX_TIMESTEP_S:
        raise UsageError(f"--timestep-s {timestep_s}: allowed 0 < timestep_s <= {MAX_TIMESTEP_S:g}")
    xml = build_xml(design, mode, timestep_s, actuator_model)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(xml)
    except OSError as e:
        raise UsageError(f"--out {out}: cannot write it: {e.strerror or e}") from None
    typer.echo(f"wrote {out}; view it with: python -m mujoco.viewer --mjcf {out}")


cli_report.register(app)
cli_validate.register(app)
cli_export.register(app)
cli_cache.register(app)


def _plain_warnings() -> None:
    """hopsweep's own warnings (their text starts `hopsweep: `, e.g. mjx_model.aot.CacheEntryWarning) as
    one `warning: ...` line on stderr, as the CLI's other warnings are, without Python's file and source."""
    shown = warnings.showwarning

    def showwarning(message, category, filename, lineno, file=None, line=None):
        text = str(message)
        if not text.startswith("hopsweep: "):
            return shown(message, category, filename, lineno, file, line)
        print(f"warning: {text.removeprefix('hopsweep: ')}", file=file or sys.stderr)

    warnings.showwarning = showwarning


def _exit(code: int | str | None, hooks: bool = True) -> NoReturn:
    """End the process as the interpreter would, without its teardown: with `hooks`, the threading
    module's exit hooks and the join of non-daemon threads (CPython's own `threading._shutdown`, which
    wakes an executor's idle workers) and the atexit handlers; then the streams flushed. Freeing every
    module and XLA's compiled programs one by one costs 0.3-0.4 s at every exit, and a command closes
    what it writes."""
    if hooks:
        threading._shutdown()
        atexit._run_exitfuncs()
    if code is not None and not isinstance(code, int):  # sys.exit("message"), as Python reports it
        print(code, file=sys.stderr)
        code = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code or 0)


def main() -> None:
    """Console-script entry point: the command, then `_exit`.

    After an interrupt the process ends once the manifest and the message are written, without the exit
    hooks: interpreter teardown with XLA's compile threads still running is what crashed (exit 139) when
    ^C landed in a compile. An exception that is not a command's exit is left to the interpreter (its
    traceback, its teardown).
    """
    _plain_warnings()
    try:
        app(prog_name="hopsweep")
    except SystemExit as e:
        _exit(e.code, hooks=e.code not in (EXIT_INTERRUPTED, EXIT_TERMINATED))
    _exit(0)
