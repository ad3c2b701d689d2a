"""``cgavs kinematics MODEL --q ...``: pose, transform and Jacobians of a robot model."""

from __future__ import annotations

import json
from pathlib import Path

import click
import numpy as np

from cgavs.commands._common import check_outputs, output_option, quiet_option, summary
from cgavs.errors import InputError
from cgavs.text import input_name

#: Suffixes ``load_model`` reads as URDF: an ``--export`` (always joint-axis YAML) named so
#: could not be read back.
URDF_SUFFIXES = (".urdf", ".xml")


def _check_export_suffix(export: str | None) -> None:
    """A usage error (exit 2), before any work, for ``--export robot.urdf``: the export is
    joint-axis YAML, and a ``.urdf``/``.xml`` name would be read back as URDF."""
    if export and export != "-" and Path(export).suffix.lower() in URDF_SUFFIXES:
        raise click.UsageError(f"--export writes joint-axis YAML, which does not match the "
                               f"suffix {Path(export).suffix} (--export {export!r}); "
                               "give it a .yaml name")


def _empty_field(fields: list[str], positions: range | list[int]) -> int | None:
    """The first of ``positions`` (0-based) whose field is empty, or ``None``: ``1,,2`` is a
    mistake, not the two values ``1, 2``."""
    return next((k for k in positions if not fields[k].strip()), None)


def _parse_q(text: str, n: int, what: str) -> list[float]:
    """Joint values of ``--q``: comma separated (spaces also separate); an empty value
    (``1,,2``, ``1,2,``) is a usage error naming its position."""
    fields = text.split(",")
    empty = _empty_field(fields, range(len(fields))) if len(fields) > 1 else None
    if empty is not None:
        raise click.BadParameter(f"{what}: empty value at position {empty + 1} in {text!r}")
    parts = " ".join(fields).split()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise click.BadParameter(f"{what}: expected {n} numbers, got {text!r}") from None
    if len(values) != n:
        raise click.BadParameter(f"{what}: expected {n} numbers, got {len(values)}")
    if not all(np.isfinite(values)):
        raise click.BadParameter(f"{what}: joint values must be finite, got {text!r}")
    return values


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _read_q_file(path: str, n: int, names: tuple[str, ...]) -> np.ndarray:
    """Rows of joint values: plain numbers (comma or whitespace separated, ``#`` comments), or
    a CSV with a header naming columns ``q1..qn`` or the joint names (e.g. trajectory.csv).
    ``path`` ``-`` reads standard input (named ``stdin`` in messages; before, '-: no such file')."""
    from cgavs.io.stdin import PIPE_EXAMPLES, STDIN_NAME, is_stdin, read_stdin_bytes

    if is_stdin(path):
        p: Path | str = STDIN_NAME
        data = read_stdin_bytes("a file of configurations", PIPE_EXAMPLES["kinematics"])
        try:
            lines = data.decode("utf-8-sig").splitlines()
        except UnicodeDecodeError as exc:
            raise InputError(p, f"cannot read: {exc}") from None
    else:
        p = Path(path)
        if not p.exists():
            raise InputError(p, "no such file")
        if p.is_dir():
            raise InputError(p, "is a folder, not a file of configurations")
        try:
            lines = p.read_text(encoding="utf-8-sig").splitlines()  # -sig: a spreadsheet's BOM
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(p, f"cannot read: {exc}") from None
    rows = [(i + 1, ln.split("#")[0].strip()) for i, ln in enumerate(lines)]
    rows = [(i, ln) for i, ln in rows if ln]
    if not rows:
        raise InputError(p, "no configurations in the file")
    cols = None
    first = rows[0][1].replace(",", " ").split()
    if not all(_is_number(x) for x in first):  # a header
        header = [h.strip() for h in rows[0][1].split(",")] if "," in rows[0][1] else first
        twice = next((h for i, h in enumerate(header) if h and h in header[:i]), None)
        if twice is not None:
            raise InputError(p, f"column {twice!r} appears twice in the header")
        for want in ([f"q{j + 1}" for j in range(n)], list(names)):
            if all(w in header for w in want):
                cols = [header.index(w) for w in want]
                break
        if cols is None:
            raise InputError(p, f"header has no columns q1..q{n} or {', '.join(names)}")
        rows = rows[1:]
    out = []
    for lineno, ln in rows:
        fields = [f.strip() for f in ln.split(",")] if "," in ln else ln.split()
        if cols is not None:
            if len(fields) != len(header):  # a shifted or cut row would read the wrong joints
                raise InputError(p, f"line {lineno}: expected {len(header)} fields (as the header), "
                                    f"got {len(fields)}")
        empty = _empty_field(fields, range(len(fields)) if cols is None else sorted(cols))
        if empty is not None:  # before 'not a number in ...', which did not say what was wrong
            raise InputError(p, f"line {lineno}: empty value at position {empty + 1} in {ln!r}")
        if cols is not None:
            fields = [fields[c] for c in cols]
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise InputError(p, f"line {lineno}: not a number in {ln!r}") from None
        if len(values) != n:
            raise InputError(p, f"line {lineno}: expected {n} joint values, got {len(values)}")
        if not all(np.isfinite(values)):
            raise InputError(p, f"line {lineno}: joint values must be finite, got {ln!r}")
        out.append(values)
    if not out:
        raise InputError(p, "no configurations in the file")
    return np.array(out)


def _check_finite(pj, model_path: str) -> None:  # noqa: ANN001 - a PoseJacobian
    """An ``InputError`` when the pose or the Jacobian overflowed (a model with lengths
    near 1e308): JSON cannot hold ``Infinity`` and the numbers mean nothing."""
    if not all(np.all(np.isfinite(a)) for a in (pj.p, pj.d, pj.J, pj.T)):
        raise InputError(model_path, "the kinematics overflow (not finite) at these joint "
                                     "values; are the model's lengths in metres?")


def _fmt_row(v: np.ndarray) -> str:
    """Fixed-point row; rounding noise below 1e-12 prints as +0 (no "-0.000000")."""
    return "  ".join(f"{(x if abs(x) >= 1e-12 else 0.0):+.6f}" for x in v)


def _text_block(model, q, pj, lines, within: bool) -> str:
    out = [f"q = [{', '.join(f'{x:.6g}' for x in q)}]"
           + ("" if within else "   (outside the joint limits)")]
    out.append(f"position  = [{_fmt_row(pj.p)}]")
    out.append(f"direction = [{_fmt_row(pj.d)}]")
    out.append("transform (base -> end effector) =")
    out += [f"  {_fmt_row(r)}" for r in pj.T]
    out.append("jacobian (rows dx dy dz, ddx ddy ddz; one column per joint) =")
    out.append("  " + "  ".join(f"{name[:9]:>9}" for name in model.joint_names))
    out += [f"  {_fmt_row(r)}" for r in pj.J]
    if lines is not None:
        out.append("joint lines L'_j (eq. 20): point | direction")
        for name, pt, d in zip(model.joint_names, lines.point, lines.direction, strict=True):
            out.append(f"  {name:>14}: {_fmt_row(pt)} | {_fmt_row(d)}")
    return "\n".join(out)


def _json_obj(obj: dict) -> str:
    """One object, one key per line, arrays compact (rows of a matrix stay on one line)."""
    return "{\n" + ",\n".join(f" {json.dumps(k)}: {json.dumps(v)}" for k, v in obj.items()) + "\n}"


def _clean(a: np.ndarray) -> list:
    """Nested lists of floats without negative zeros (stable, readable JSON)."""
    return (np.asarray(a, dtype=float) + 0.0).tolist()


@click.command("kinematics")
@click.argument("model_path", metavar="MODEL", type=click.Path(dir_okay=False))
@click.option("--q", "qs", multiple=True, metavar="Q1,Q2,...",
              help="Joint values (rad / m), comma separated; repeat for several configurations. "
                   "Default: q = 0.")
@click.option("--q-file", type=click.Path(dir_okay=False, allow_dash=True), default=None,
              help="File of configurations, one per line (numbers, or a CSV with columns "
                   "q1..qn such as simulate's trajectory.csv); '-' reads standard input.")
@click.option("--deg", is_flag=True, help="Revolute joint values are in degrees.")
@click.option("--json", "as_json", is_flag=True,
              help="JSON: one object per configuration (a list for several).")
@click.option("--lines", "with_lines", is_flag=True,
              help="Also print the current joint-axis lines L'_j (eq. 20).")
@click.option("--base-link", default=None, help="URDF: first link of the chain.")
@click.option("--tip-link", default=None, help="URDF: last link of the chain (end effector).")
@click.option("--export", "export", type=click.Path(dir_okay=False), default=None,
              help="Also write the model in the joint-axis YAML form (converts a DH table or "
                   "a URDF chain).")
@output_option(required=False, help="Output file (default '-': stdout).")
@quiet_option
def kinematics(model_path: str, qs: tuple[str, ...], q_file: str | None, deg: bool,
               as_json: bool, with_lines: bool, base_link: str | None, tip_link: str | None,
               export: str | None, output: str | None, quiet: bool) -> None:
    """Forward kinematics and pose Jacobian of a robot model at given joint values.

    MODEL is a joint-axis YAML (configs/robots/*.yaml), a DH-table YAML or a URDF file.
    Prints the end-effector point, its line's unit direction, the 4x4 transform and the 6 x n
    Jacobian of [position, direction] (docs/robot.md).

    \b
    Examples:
      cgavs kinematics configs/robots/panda.yaml --q 0,-0.3,0,-2.2,0,2,0.8
      cgavs kinematics configs/robots/ptu.yaml --q 10,5 --deg --json
      cgavs kinematics robot.urdf --tip-link tool0 --q-file run/trajectory.csv --json -o k.json
      cgavs kinematics robot.urdf --tip-link tool0 --export configs/robots/myrobot.yaml
    """
    from cgavs.io.atomic import atomic_open, atomic_write_text, check_output
    from cgavs.io.robot_model import load_model, model_to_yaml
    from cgavs.robot import joint_lines, pose_jacobian

    if export == "-" and (output or "-") == "-":
        raise click.UsageError("--export - and the output both go to stdout; give -o FILE or "
                               "an --export file")
    _check_export_suffix(export)
    check_outputs({"-o": output, "--export": export}, {"model": model_path, "q_file": q_file})
    for path in (output, export):  # a bad -o fails before --export is written, and vice versa
        if path is not None:
            check_output(path)
    model = load_model(model_path, base_link=base_link, tip_link=tip_link)
    rows = [_parse_q(text, model.n, "--q") for text in qs]
    q = np.array(rows, dtype=float).reshape(-1, model.n)
    if q_file is not None:
        q = np.concatenate([q, _read_q_file(q_file, model.n, model.joint_names)])
    if q.shape[0] == 0:
        q = np.zeros((1, model.n))
    if deg:
        q = np.where(model.revolute, np.deg2rad(q), q)
    if not np.all(np.isfinite(q)):  # finite values in degrees overflowing is all that is left
        raise InputError(input_name(q_file), "joint values must be finite")
    pj = pose_jacobian(model, q)
    _check_finite(pj, model_path)
    lines = joint_lines(model, q) if with_lines else None
    within = model.within_limits(q, tol=1e-12)
    if as_json:
        objs = []
        for i in range(q.shape[0]):
            obj = {"q": _clean(q[i]), "position": _clean(pj.p[i]),
                   "direction": _clean(pj.d[i]), "transform": _clean(pj.T[i]),
                   "jacobian": _clean(pj.J[i]), "within_limits": bool(within[i])}
            if lines is not None:
                obj["joint_lines"] = [{"name": name, "point": _clean(lines.point[i, j]),
                                       "direction": _clean(lines.direction[i, j])}
                                      for j, name in enumerate(model.joint_names)]
            objs.append(obj)
        blocks = [_json_obj(o) for o in objs]
        text = (blocks[0] if len(blocks) == 1 else "[\n" + ",\n".join(blocks) + "\n]") + "\n"
    else:
        head = (f"# {model.name}: {model.n} joints ({', '.join(model.joint_names)}); "
                "metres, radians")
        blocks = [_text_block(model, q[i], type(pj)(pj.p[i], pj.d[i], pj.J[i], pj.T[i]),
                              None if lines is None else type(lines)(lines.direction[i],
                                                                      lines.point[i]),
                              bool(within[i])) for i in range(q.shape[0])]
        text = head + "\n" + "\n\n".join(blocks) + "\n"
    if export is not None:
        atomic_write_text(export, model_to_yaml(model))
    with atomic_open(output or "-", "w") as fh:
        fh.write(text)
    outside = int(np.count_nonzero(~within))
    note = f", {outside} outside the joint limits" if outside else ""
    summary(f"kinematics: {model.name} ({model.n} joints), {q.shape[0]} configuration(s){note}",
            quiet)
