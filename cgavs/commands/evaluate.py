"""``cgavs evaluate``: score estimate results against synthetic ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import click

from cgavs.commands._common import check_outputs, quiet_option, summary, warn
from cgavs.text import counted


def _truth_not_stdin(ctx: click.Context, param: click.Parameter, value: str) -> str:
    """click callback of TRUTH: ``-`` (stdin) is a usage error; only RESULTS may be piped."""
    if value == "-":
        raise click.BadParameter("the truth cannot be read from stdin ('-'); give truth.json "
                                 "or its folder (RESULTS may be '-')")
    return value


def report_is_json(as_json: bool, output: str) -> bool:
    """Whether the report is JSON: with ``--json``, else when the ``-o`` file ends in ``.json``
    (any letter case); stdout and every other name get the table."""
    return as_json or (output != "-" and Path(output).suffix.lower() == ".json")


@click.command("evaluate")
@click.argument("results", type=click.Path(dir_okay=False, allow_dash=True))
@click.argument("truth", type=click.Path(), callback=_truth_not_stdin)
@click.option("--json", "as_json", is_flag=True,
              help="Machine-readable JSON report (with per-frame errors); the default for an "
                   "-o file ending in .json.")
@click.option("--match", "match_by", type=click.Choice(["auto", "frame", "stamp"]), default="auto",
              show_default=True, help="Pair results with truth frames by frame index or by stamp (MCAP).")
@click.option("--allow-missing", is_flag=True,
              help="Truth frames without a result row count as not detected instead of an error.")
@click.option("-o", "--output", "output", default="-", show_default=True, type=click.Path(),
              help="Report file ('-' for stdout): JSON when it ends in .json or with --json, "
                   "else the table.")
@quiet_option
def evaluate(results: str, truth: str, as_json: bool, match_by: str, allow_missing: bool,
             output: str, quiet: bool) -> None:
    """Score RESULTS (estimate CSV/JSONL/MCAP) against TRUTH (truth.json or its folder).
    RESULTS '-' reads standard input (its format told by the content); TRUTH cannot be '-'.

    Detection rate, success rate (axis within 10 deg and its centre within 0.2 of the
    axis length, in 3D and per image), and for detected frames the median and 95th
    percentile of the 2D line angle/offset errors per camera, the 3D axis angle error and
    the distances of x_Mref from the true axis and from the true mass centre (mm).

    \b
    Example:
      cgavs estimate sample_data/scenes --calib sample_data/rig.yaml -o refs.csv
      cgavs evaluate refs.csv sample_data/scenes/truth.json
      cgavs estimate sample_data/scenes --calib sample_data/rig.yaml -q -o - \\
        | cgavs evaluate - sample_data/scenes -o report.json
    """
    import os

    from cgavs.io.atomic import atomic_write_text
    from cgavs.pipelines.evaluate import evaluate_files, format_table

    truth_file = os.path.join(truth, "truth.json") if os.path.isdir(truth) else truth
    check_outputs({"-o": output}, {"results_file": results, "truth_file": truth_file})
    report = evaluate_files(results, truth, match_by=match_by, allow_missing=allow_missing)
    text = json.dumps(report, indent=1) + "\n" if report_is_json(as_json, output) else format_table(report)
    if output == "-":
        click.echo(text, nl=False)
    else:
        atomic_write_text(output, text)
    truncated = report.get("results_truncated")
    for w in report.get("warnings", ()):
        if w != truncated:  # (the error line below says it)
            warn(w)
    det = report["detection_rate"]
    suc = report["success_rate"]
    summary(f"evaluated {counted(report['frames'], 'frame')}: detection {100 * det:.1f} %, success "
            + ("n/a" if suc is None else f"{100 * suc:.1f} %"), quiet)
    if truncated:  # a truncated results MCAP: scored what was read, then exit 1 (as estimate)
        from cgavs.errors import InputError

        raise InputError(None, truncated)
