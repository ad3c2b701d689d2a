"""The board of ``cgavs calibrate --board-config FILE``: a board YAML (``type, cols, rows,
square, marker, dictionary, legacy, detector, min_corners``), a calibration file's ``board:``
section (what calibrate writes, with ``counts``), or the ``board:`` section of a ``cgavs synth
calibration`` truth.yaml (ChArUco ``squares_x``/``squares_y``, its ``cols``/``rows`` counting
inner corners). Unknown keys and wrong types are :class:`~cgavs.errors.ConfigError` naming the
file and the key.
"""

from __future__ import annotations

from cgavs.errors import ConfigError
from cgavs.io.config import Field, load_yaml, validate


def read_board_config(path: str, cli: dict) -> dict:
    """Board options from a YAML file (see the module docstring); ``cli``, the options given on
    the command line (``None``: not given), win."""
    schema = {
        "type": Field(str, None), "cols": Field(int, None), "rows": Field(int, None),
        "square": Field(float, None), "marker": Field((float, type(None)), None),
        "dictionary": Field(str, None), "legacy": Field(bool, None),
        "detector": Field(str, None), "min_corners": Field(int, None),
        "counts": Field(str, None, doc="what cols/rows count (written by calibrate)"),
        "squares_x": Field(int, None, doc="ChArUco squares across ('cgavs synth calibration')"),
        "squares_y": Field(int, None, doc="ChArUco squares down ('cgavs synth calibration')"),
    }
    data = load_yaml(path)
    if (isinstance(data, dict) and isinstance(data.get("board"), dict)
            and not set(map(str, data)) & set(schema)):
        data = data["board"]  # a calibration file (or its ``board:`` section): its board
    elif isinstance(data, dict) and {"image_size", "left", "right"} <= set(map(str, data)):
        raise ConfigError(path, "board", "a calibration without a board: section (from 'cgavs "
                                         "synth rig'?); give a board config or --cols/--rows/--square")
    cfg = validate(data, schema, path)
    _squares_to_cols_rows(cfg, cli.get("type"), path)
    merged = {k: v for k, v in cfg.items() if v is not None}
    merged.update({k: v for k, v in cli.items() if v is not None})
    for key in ("cols", "rows", "square"):
        if key not in merged:
            raise ConfigError(path, key, "missing (give it in the file or on the command line)")
    _check_counts(merged, path)
    return merged


def _squares_to_cols_rows(cfg: dict, cli_type: str | None, path: str) -> None:
    """A board in ``cgavs synth calibration``'s convention (its truth.yaml ``board:``:
    ``cols``/``rows`` count a ChArUco board's inner corners, ``squares_x``/``squares_y`` its
    squares) to calibrate's (``cols``/``rows`` count ChArUco squares), in place: ``cols``,
    ``rows`` become ``squares_x``, ``squares_y``; ``cols``/``rows`` given beside them must be
    one less. ``squares_x/y`` are dropped; they are refused for a chessboard."""
    sx, sy = cfg.pop("squares_x", None), cfg.pop("squares_y", None)
    if sx is None and sy is None:
        return
    first = "squares_x" if sx is not None else "squares_y"
    kind = cli_type or cfg.get("type") or "chessboard"
    if kind != "charuco":
        raise ConfigError(path, first, "squares_x/squares_y describe a ChArUco board "
                                       f"(type: charuco), got type {kind}")
    if sx is None or sy is None:
        missing, given = ("squares_x", "squares_y") if sx is None else ("squares_y", "squares_x")
        raise ConfigError(path, missing, f"missing ({given} is given)")
    if cfg.get("counts") is not None:
        raise ConfigError(path, "counts", "not with squares_x/squares_y (cols/rows beside them "
                                          "count inner corners, as cgavs synth writes them)")
    for key, squares, name in (("cols", sx, "squares_x"), ("rows", sy, "squares_y")):
        inner = cfg.get(key)
        if inner is not None and inner != squares - 1:
            raise ConfigError(path, name, f"{squares} squares do not go with {key}: {inner} inner "
                                          f"corners ({name} is {key} + 1)")
        cfg[key] = squares


def _check_counts(board: dict, path: str) -> None:
    """``counts`` (calibrate writes it: ``inner corners`` for a chessboard, ``squares`` for
    ChArUco) must be what cols/rows of the board type count; it is then dropped."""
    counts = board.pop("counts", None)
    kind = board.get("type", "chessboard")
    expected = "squares" if kind == "charuco" else "inner corners"
    if counts is not None and counts != expected:
        raise ConfigError(path, "counts", f"cols/rows of a {kind} count {expected}, got {counts!r}")
