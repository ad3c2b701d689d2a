"""The CLI frame: version, help, one-line errors with exit 1, --debug tracebacks, usage 2."""

from __future__ import annotations

import subprocess
import sys

import click
import pytest
from click.testing import CliRunner

from cgavs import __version__
from cgavs import cli as cli_module
from cgavs.errors import ConfigError, InputError


@pytest.fixture()
def demo_commands(monkeypatch):
    """Register throw-away commands that fail in known ways."""

    @click.command("boom-input")
    def boom_input():
        raise InputError("data/calib.yaml", "missing key 'K'\nsecond line")

    @click.command("boom-bug")
    def boom_bug():
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(cli_module.cli, "commands", {**cli_module.cli.commands,
                                                    "boom-input": boom_input,
                                                    "boom-bug": boom_bug})
    return cli_module.cli


def test_version_is_the_package_version():
    result = CliRunner().invoke(cli_module.cli, ["--version"])
    assert result.exit_code == 0
    assert __version__ in result.output


def test_help_lists_usage():
    result = CliRunner().invoke(cli_module.cli, ["--help"])
    assert result.exit_code == 0
    assert "Usage:" in result.output


def test_cgavs_error_is_one_line_exit_1(demo_commands):
    result = CliRunner().invoke(demo_commands, ["boom-input"])
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert lines == ["cgavs: error: data/calib.yaml: missing key 'K' second line"]


def test_unexpected_exception_is_one_line_without_traceback(demo_commands):
    result = CliRunner().invoke(demo_commands, ["boom-bug"])
    assert result.exit_code == 1
    assert "Traceback" not in result.stderr
    assert result.stderr.strip().startswith("cgavs: error: unexpected ZeroDivisionError")


def test_debug_reraises(demo_commands):
    result = CliRunner().invoke(demo_commands, ["--debug", "boom-input"])
    assert result.exit_code == 1
    assert isinstance(result.exception, InputError)


def test_usage_error_keeps_status_2():
    result = CliRunner().invoke(cli_module.cli, ["no-such-command"])
    assert result.exit_code == 2


def test_config_error_names_file_and_key():
    assert str(ConfigError("sim.yaml", "controller.K", "expected a number")) == (
        "sim.yaml: controller.K: expected a number")


def test_registered_commands_import_and_have_help():
    """Every command in COMMANDS must load and show --help with an example."""
    runner = CliRunner()
    for name in cli_module.COMMANDS:
        result = runner.invoke(cli_module.cli, [name, "--help"])
        assert result.exit_code == 0, (name, result.output)
        assert "cgavs " + name in result.output or "Example" in result.output, name


def test_console_script_runs():
    out = subprocess.run([sys.executable, "-m", "cgavs.cli", "--version"], capture_output=True,
                         text=True, check=True)
    assert __version__ in out.stdout


def test_broken_pipe_is_quiet(tmp_path):
    """Piping a table into a reader that exits early gives no traceback and no error line."""
    script = ("import click, sys\n"
              "from cgavs import cli as c\n"
              "@click.command('flood')\n"
              "def flood():\n"
              "    for i in range(200000):\n"
              "        click.echo('x' * 50)\n"
              "c.cli.add_command(flood)\n"
              "sys.argv = ['cgavs', 'flood']\n"
              "c.main()\n")
    proc = subprocess.run(f"{sys.executable} -c \"{script}\" | head -n 1", shell=True,
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.stdout == "x" * 50 + "\n"
    assert "Traceback" not in proc.stderr
    assert "error" not in proc.stderr


def test_short_help_matches_each_command():
    """The static listing used by `cgavs --help` says what each command's docstring says."""
    ctx = click.Context(cli_module.cli)
    assert set(cli_module.SHORT_HELP) == set(cli_module.COMMANDS)
    for name, text in cli_module.SHORT_HELP.items():
        cmd = cli_module.cli.get_command(ctx, name)
        assert cmd.get_short_help_str(limit=1000) == text, name


def test_top_level_help_imports_no_command():
    code = ("import sys\nfrom cgavs import cli\n"
            "try:\n    cli.cli.main(['--help'], prog_name='cgavs')\nexcept SystemExit:\n    pass\n"
            "print('numpy' in sys.modules, any(m.startswith('cgavs.commands.') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False False"


def test_plane_test_defaults_are_the_core_defaults():
    """estimate and triangulate show the defaults StereoParams really uses."""
    import math

    from cgavs.vision.stereo import StereoParams

    ctx = click.Context(cli_module.cli)
    for name in ("estimate", "triangulate"):
        params = {p.name: p for p in cli_module.cli.get_command(ctx, name).params}
        expected = math.degrees(StereoParams().min_plane_angle)
        assert params["min_plane_angle"].default == pytest.approx(expected)
        assert params["max_plane_ratio"].default == StereoParams().max_plane_ratio
