"""The `hopsweep` command line: run, check and mjcf here; report and validate commands register themselves."""

from __future__ import annotations

import functools
import signal
import sys
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from design import search
from design.space import DesignSpace
from mjx_model import runtime
from mjx_model.mjcf import MODES, build_xml, timestep_ratio
from mjx_model.params import Design, DesignError
from results import constraints as cons
from results import dataset
from results.dataset import RunFolderError
from sweep import assemble, cli_report, cli_validate, config, estimate, progress, runner
from sweep.config import ConfigError

EXIT_USAGE = 2
"""Exit status for a bad config, design or run folder (as for a usage error)."""
EXIT_INTERRUPTED = 130
"""Exit status after SIGINT (128 + 2, the shell convention)."""

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Design sweeps of a one-legged tripod hopping robot in MuJoCo MJX.",
)


def user_errors(fn):
    """Turn config, design and run-folder errors into a message on stderr and exit status 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (ConfigError, DesignError, RunFolderError, cons.ConstraintError) as e:
            typer.echo(f"error: {e}", err=True)
            raise typer.Exit(EXIT_USAGE) from None

    return wrapper


ConfigArg = Annotated[
    Path, typer.Argument(metavar="CONFIG", help="the sweep config (YAML)", show_default=False)
]


@app.command()
@user_errors
def run(
    config_path: ConfigArg,
    resume: Annotated[bool, typer.Option("--resume", help="skip chunks already written")] = False,
    output: Annotated[
        Path | None, typer.Option("--output", help="run folder (default: the config's)")
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="replace a run already in the folder")
    ] = False,
) -> None:
    """Simulate every variant of CONFIG into a parquet run folder, then print a short summary."""
    cfg = config.load(config_path)
    runtime.configure(quiet=True)
    signal.signal(signal.SIGINT, signal.default_int_handler)  # even where the parent ignores SIGINT
    try:
        result = runner.run(
            cfg, output=output, resume=resume, overwrite=overwrite, progress=progress.for_stream(sys.stderr)
        )
    except KeyboardInterrupt:
        out = output or cfg.output_dir()
        done = len(dataset.finished_chunks(out))
        typer.echo(
            f"interrupted: {done} chunks written in {out}; `hopsweep run {config_path} --resume"
            f"{f' --output {output}' if output else ''}` finishes the run",
            err=True,
        )
        raise typer.Exit(EXIT_INTERRUPTED) from None
    df = dataset.read_run(result.output)
    typer.echo(
        f"{result.output}: {len(df)} rows ({result.chunks_run} chunks run, "
        f"{result.chunks_skipped} already written)"
    )
    summary = cons.summarise(df, cfg.constraint_list(), cfg.objective_list())
    typer.echo(cons.format_summary(summary))
    written = search.write(result.output, df, cfg.objective_list(), summary)
    typer.echo(f"feasible set, Pareto front and best designs: {written['best'].parent}/")


@app.command()
@user_errors
def optimise(
    config_path: ConfigArg,
    output: Annotated[
        Path | None, typer.Option("--output", help="folder for _optimise/ (default: the config's output)")
    ] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="continue the search already in the folder")
    ] = False,
    starts: Annotated[int | None, typer.Option("--starts", min=1, help="override optimise.starts")] = None,
    steps: Annotated[int | None, typer.Option("--steps", min=1, help="override optimise.steps")] = None,
) -> None:
    """Optimise CONFIG's `optimise.parameters` on the thesis model; re-check the answers with its engine."""
    from design import optimise as opt

    cfg = config.load(config_path)
    if cfg.optimise is not None and (starts or steps):
        changes = {k: v for k, v in (("starts", starts), ("steps", steps)) if v}
        cfg = cfg.model_copy(update={"optimise": cfg.optimise.model_copy(update=changes)})
    runtime.configure(quiet=True)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        outcome = runner.optimise(cfg, output=output, resume=resume, progress=progress.for_stream(sys.stderr))
    except KeyboardInterrupt:
        again = f"hopsweep optimise {config_path} --resume" + (f" --output {output}" if output else "")
        typer.echo(f"interrupted: `{again}` continues the search from its finished batches", err=True)
        raise typer.Exit(EXIT_INTERRUPTED) from None
    typer.echo(f"{outcome.output / opt.FOLDER}: history and re-checked designs")
    typer.echo(opt.format_outcome(outcome))


@app.command()
@user_errors
def check(config_path: ConfigArg) -> None:
    """Validate CONFIG and print its variants, chunks and a rough memory and run-time estimate."""
    cfg = config.load(config_path)
    sp = assemble.design_space(cfg)
    est = estimate.estimate(sp, cfg.engine_options(), len(cfg.constraints))
    last = sp.n_variants - (sp.n_chunks - 1) * sp.chunk_size
    out = cfg.output_dir()
    written = len(dataset.finished_chunks(out))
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
        f"steps per variant: {cfg.engine_options().n_steps} ({cfg.duration_s:g} s at {cfg.timestep_s:g} s)",
        f"estimated memory: {est.memory_bytes / 2**30:.2f} GiB peak; parquet at most "
        f"{est.disk_bytes / 2**20:.1f} MiB",
        f"estimated run time: {est.run_s:.0f} s ({est.run_s / 60:.1f} min)",
        f"  ({est.basis})",
        f"output: {out}" + (f" ({written} of {sp.n_chunks} chunks already written)" if written else ""),
        _timestep_line(sp, cfg.timestep_s),
    ]
    typer.echo("\n".join(lines))


def _timestep_line(sp: DesignSpace, timestep_s: float) -> str:
    """How many variants are too stiff for the timestep (mjcf.timestep_ratio above 0.5)."""
    chunks = map(sp.chunk, range(sp.n_chunks))
    ratio = np.concatenate([np.atleast_1d(timestep_ratio(c.designs, timestep_s))[: c.n_rows] for c in chunks])
    coarse = int(np.sum(ratio > 0.5))
    advice = f"; {coarse} variants above 0.5: shorten timestep_s for them" if coarse else ""
    return f"fastest model rate x timestep: at most {ratio.max():.2f}{advice}"


def _parse_sets(pairs: list[str]) -> dict[str, str]:
    allowed = ("actuator", *Design.field_names())
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or key not in allowed:
            raise ConfigError([f"--set {pair}: expected KEY=VALUE with KEY one of {', '.join(allowed)}"])
        out[key] = value
    return out


def _float(key: str, value: str) -> float:
    try:
        return float(value)
    except ValueError:
        raise ConfigError([f"--set {key}={value}: {key} takes a number"]) from None


@app.command()
@user_errors
def mjcf(
    out: Annotated[Path, typer.Option("--out", help="MJCF file to write", show_default=False)],
    config_path: Annotated[
        Path | None, typer.Argument(metavar="[CONFIG]", help="a sweep config (optional)")
    ] = None,
    variant: Annotated[int, typer.Option("--variant", help="row of the config's design space")] = 0,
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="KEY=VALUE: a design field or actuator")
    ] = None,
    mode: Annotated[str | None, typer.Option("--mode", help=f"one of {', '.join(MODES)}")] = None,
    timestep_s: Annotated[float | None, typer.Option("--timestep-s", help="simulation timestep")] = None,
) -> None:
    """Write the MJCF of one design (a config's variant and/or --set values) for `python -m mujoco.viewer`."""
    sets = _parse_sets(set_ or [])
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
        mode, timestep_s = mode or cfg.mode, timestep_s or cfg.timestep_s
    else:
        design = Design.from_catalogue(actuator, **fields) if actuator else Design(**fields).validated()
    mode, timestep_s = mode or "vertical", timestep_s or 0.0005
    if mode not in MODES:
        raise ConfigError([f"--mode {mode}: allowed {', '.join(MODES)}"])
    if not 0 < timestep_s <= 0.005:
        raise ConfigError([f"--timestep-s {timestep_s}: allowed 0 < timestep_s <= 0.005"])
    xml = build_xml(design, mode, timestep_s)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(xml)
    typer.echo(f"wrote {out}; view it with: python -m mujoco.viewer --mjcf {out}")


cli_report.register(app)
cli_validate.register(app)


def main() -> None:
    """Console-script entry point."""
    app()
