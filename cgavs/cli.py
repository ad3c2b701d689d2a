"""The ``cgavs`` command line: a click group whose subcommands are loaded lazily.

Each subcommand lives in ``cgavs/commands/<name>.py`` and is imported only when it is
invoked (or when ``--help`` lists it), so ``cgavs --help`` stays fast. A subcommand parses
its options, calls one pipeline function and reports; no maths here.

Errors: any :class:`cgavs.errors.CgavsError` becomes one line ``cgavs: error: <message>``
on stderr with exit status 1; any other exception becomes one line naming its type (also
status 1). ``cgavs --debug ...`` (or ``CGAVS_DEBUG=1``) re-raises with the traceback.
click's usage errors keep their status 2.
"""

from __future__ import annotations

import importlib
import os
import sys

import click

from cgavs import __version__
from cgavs.errors import CgavsError

#: name -> "module:attribute" of every working subcommand. Add a line when a command works.
COMMANDS: dict[str, str] = {
    "calibrate": "cgavs.commands.calibrate:calibrate",
    "synth": "cgavs.commands.synth:synth",
    "evaluate": "cgavs.commands.evaluate:evaluate",
    "estimate": "cgavs.commands.estimate:estimate",
    "triangulate": "cgavs.commands.triangulate:triangulate",
    "simulate": "cgavs.commands.simulate:simulate",
    "kinematics": "cgavs.commands.kinematics:kinematics",
}


#: name -> the one-line help shown by ``cgavs --help``, so that listing the commands imports
#: none of them (numpy alone costs ~0.25 s). tests/test_cli_frame.py keeps it equal to each
#: command's own first docstring line.
SHORT_HELP: dict[str, str] = {
    "calibrate": "Calibrate a stereo rig from chessboard or ChArUco image pairs.",
    "estimate": "3D symmetry references (x_Mref, L_Mref, L_Vref) of a coloured object in stereo images.",
    "evaluate": "Score RESULTS (estimate CSV/JSONL/MCAP) against TRUTH (truth.json or its folder).",
    "kinematics": "Forward kinematics and pose Jacobian of a robot model at given joint values.",
    "simulate": "Simulate a robot tracking a pose reference with a sliding-mode controller.",
    "synth": "Synthetic data with exact ground truth.",
    "triangulate": "Recompute x_Mref, L_Mref and L_Vref of every row of FEATURES (an estimate results "
                   "file) from its 2D columns, e.g. with a new calibration.",
}


class LazyGroup(click.Group):
    """A click group that imports a subcommand's module only when needed."""

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """List the commands from :data:`SHORT_HELP` without importing them."""
        rows = []
        for name in self.list_commands(ctx):
            if name in SHORT_HELP:
                rows.append((name, SHORT_HELP[name]))
                continue
            cmd = self.get_command(ctx, name)
            if cmd is not None and not cmd.hidden:
                rows.append((name, cmd.get_short_help_str(limit=formatter.width - 6 - len(name))))
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(super().list_commands(ctx)) | set(COMMANDS))

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name in COMMANDS:
            module_name, attr = COMMANDS[cmd_name].split(":")
            return getattr(importlib.import_module(module_name), attr)
        return super().get_command(ctx, cmd_name)

    def invoke(self, ctx: click.Context):  # noqa: ANN201 - click's signature
        try:
            return super().invoke(ctx)
        except (click.ClickException, click.exceptions.Exit, click.Abort):
            raise
        except CgavsError as exc:
            if _debug(ctx):
                raise
            _fail(str(exc))
        except KeyboardInterrupt:
            if _debug(ctx):
                raise
            _fail("interrupted")
        except BrokenPipeError:
            # `cgavs estimate ... -o - | head`: the reader went away; stop quietly like cat does.
            _silence_stdout()
            sys.exit(1)
        except OSError as exc:
            # a failed read or write that no command turned into an InputError: name the file
            # when the error knows it, else it was the standard output (`-o -` to a full disk)
            if _debug(ctx):
                raise
            reason = exc.strerror or str(exc)
            if exc.filename is not None:
                _fail(f"{exc.filename}: {reason}")
            _silence_stdout()
            _fail(f"cannot write to the standard output: {reason}")
        except Exception as exc:  # noqa: BLE001 - the last line of defence of a CLI
            if _debug(ctx):
                raise
            _fail(f"unexpected {type(exc).__name__}: {exc} (rerun with --debug for the traceback)")


def _debug(ctx: click.Context) -> bool:
    root = ctx.find_root()
    return bool((root.obj or {}).get("debug")) or os.environ.get("CGAVS_DEBUG") == "1"


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush cannot raise again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def _fail(message: str) -> None:
    message = " ".join(str(message).split())  # always exactly one line
    click.echo(f"cgavs: error: {message}", err=True)
    sys.exit(1)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="cgavs")
@click.option("--debug", is_flag=True, help="Show the full traceback of an error.")
@click.pass_context
def cli(ctx: click.Context, debug: bool) -> None:
    """Visual servoing with reflectional symmetries and Conformal Geometric Algebra.

    \b
    Pipeline:
      cgavs calibrate pairs/ --cols 9 --rows 6 --square 0.025 -o calib.yaml
      cgavs estimate scenes/ --calib calib.yaml --color red -o refs.csv
      cgavs simulate configs/paper_section6.yaml -o run/
    """
    ctx.obj = {"debug": debug}


def main() -> None:
    """Console-script entry point."""
    cli(prog_name="cgavs")


if __name__ == "__main__":  # pragma: no cover
    main()
