"""``cgavs simulate CONFIG.yaml -o OUT_DIR``: closed-loop pose tracking (paper Section VI)."""

from __future__ import annotations

import sys

import click

from cgavs.commands._common import check_outputs, output_option, quiet_option, summary, warn


def _check_sweeps(ctx: click.Context, param: click.Parameter, value: tuple[str, ...]) -> tuple[str, ...]:
    """A malformed ``--sweep`` (also a key swept twice, a value given twice, an empty value)
    is a usage error (exit 2), before any file is read."""
    from cgavs.errors import InputError
    from cgavs.io.sweep import parse_sweeps

    try:
        parse_sweeps(value)
    except InputError as exc:
        raise click.BadParameter(exc.message.removeprefix("--sweep: ").removeprefix("--sweep ")
                                 ) from None
    return value


@click.command("simulate")
@click.argument("config", type=click.Path(dir_okay=False))
@output_option(help="Output folder (trajectory.csv, metrics.json, PNG plots).", folder=True)
@click.option("--references", type=click.Path(dir_okay=False), default=None,
              help="References file from 'cgavs estimate' (overrides reference.*).")
@click.option("--sweep", "sweeps", multiple=True, metavar="KEY=V1,V2,...", callback=_check_sweeps,
              help="Run one simulation per value (repeat for a product); batchable keys "
                   "(gains, epsilon, initial_q, disturbance) run in one vectorised batch.")
@quiet_option
def simulate(config: str, output: str, references: str | None, sweeps: tuple[str, ...],
             quiet: bool) -> None:
    """Simulate a robot tracking a pose reference with a sliding-mode controller.

    \b
    Examples:
      cgavs simulate configs/paper_section6.yaml -o run/
      cgavs simulate configs/ptu_tracking.yaml --references refs.csv -o ptu/
      cgavs simulate configs/paper_section6.yaml --sweep controller.epsilon=10,50,200 -o eps/
    """
    from cgavs.io.sweep import parse_sweeps
    from cgavs.pipelines.simulate import run_simulate

    if references is not None:
        # --references sets reference.kind and reference.file of every run: a sweep of them
        # would label runs by values that are not used
        clash = next((sw.key for sw in parse_sweeps(sweeps)
                      if sw.key in ("reference", "reference.kind", "reference.file")), None)
        if clash is not None:
            raise click.UsageError(f"--references and --sweep {clash} both set the references of "
                                   "every run; drop one")
    check_outputs({"-o": output}, {"config": config, "references": references}, folders={"-o"})
    bars = []

    def progress(total: int):
        if quiet:
            return None
        from tqdm import tqdm

        bar = tqdm(total=total, desc="simulate", unit="step", file=sys.stderr,
                   leave=False, dynamic_ncols=True, mininterval=0.5,
                   disable=None)  # None: no bar when stderr is not a terminal
        bars.append(bar)
        return bar.update

    try:
        result = run_simulate(config, output, references, sweeps, progress,
                              check_inputs=lambda files: check_outputs({"-o": output}, files,
                                                                       folders={"-o"}))
    finally:
        for bar in bars:
            bar.close()
    for r in result.runs:  # warnings also with --quiet (one rule for every command)
        tag = f"{r.cfg.label}: " if r.cfg.label else ""
        for w in r.report["warnings"]:
            warn(f"{tag}{w}")
    if quiet:
        return
    parts = []
    for r in result.runs[:6]:
        m, task = r.report["metrics"], r.report["task"]
        errs = []
        if task in ("pose", "position"):
            errs.append(f"pos rms {m['position_error']['rms_after_m'] * 1000:.3g} mm")
        if task in ("pose", "direction", "look_at"):
            errs.append(f"dir rms {m['direction_error']['rms_after_deg']:.3g} deg")
        parts.append(f"{(r.cfg.label + ' ') if r.cfg.label else ''}{', '.join(errs)} after "
                     f"{m['after_s']:g} s")
    more = f" (+{len(result.runs) - 6} more)" if len(result.runs) > 6 else ""
    r0 = result.runs[0].report
    laws = "/".join(dict.fromkeys(r.report["law"] for r in result.runs))
    summary(f"simulate: {len(result.runs)} run(s), {r0['robot']} {laws} "
            f"{r0['steps']} steps, loop {result.wall_time:.2f} s; " + "; ".join(parts) + more
            + f" -> {result.output}", quiet)
