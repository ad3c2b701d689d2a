"""``cgavs kinematics``: JSON per ARCHITECTURE.md, text output, q files, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from cgavs.cli import cli
from cgavs.io.robot_model import load_model
from cgavs.robot import forward

ROOT = Path(__file__).resolve().parents[1]
PANDA = str(ROOT / "configs" / "robots" / "panda.yaml")
PTU = str(ROOT / "configs" / "robots" / "ptu.yaml")


def _run(*args):
    return CliRunner().invoke(cli, list(args))


def test_json_single_configuration_matches_the_library():
    q = [0.1, -0.3, 0.2, -2.0, 0.1, 1.8, 0.5]
    res = _run("kinematics", PANDA, "--q", ",".join(map(str, q)), "--json", "--quiet")
    assert res.exit_code == 0, res.output
    obj = json.loads(res.stdout)
    assert {"q", "position", "direction", "transform", "jacobian"} <= set(obj)
    pose = forward(load_model(PANDA), q)
    assert np.allclose(obj["position"], pose.p, atol=1e-15)
    assert np.allclose(obj["direction"], pose.d, atol=1e-15)
    assert np.allclose(obj["transform"], pose.T, atol=1e-15)
    J = np.array(obj["jacobian"])
    assert J.shape == (6, 7)
    # the Jacobian column of joint 1 (z axis through the origin) is z x p for position
    assert np.allclose(J[:3, 0], np.cross([0, 0, 1], pose.p))


def test_json_list_from_repeated_q_and_q_file_with_header(tmp_path):
    f = tmp_path / "traj.csv"
    f.write_text("t,q1,q2,u1,u2\n0.0,0.5,0.1,9,9\n0.1,-0.5,0.2,9,9\n")
    res = _run("kinematics", PTU, "--q", "0,0", "--q-file", str(f), "--json", "--lines",
               "-o", str(tmp_path / "k.json"))
    assert res.exit_code == 0, res.output
    objs = json.loads((tmp_path / "k.json").read_text())
    assert [o["q"] for o in objs] == [[0.0, 0.0], [0.5, 0.1], [-0.5, 0.2]]
    assert np.allclose(objs[0]["direction"], [1, 0, 0])  # optical axis forward at q = 0
    assert objs[1]["joint_lines"][0]["name"] == "pan"
    assert "3 configuration(s)" in res.stderr


def test_degrees_and_text_output():
    res = _run("kinematics", PTU, "--q", "90,0", "--deg")
    assert res.exit_code == 0, res.output
    assert "direction = [+0.000000  +1.000000  +0.000000]" in res.stdout  # panned left
    assert "jacobian" in res.stdout and "transform" in res.stdout


def test_errors_are_one_line(tmp_path):
    res = _run("kinematics", PTU, "--q", "1,2,3")
    assert res.exit_code == 2
    bad = tmp_path / "q.txt"
    bad.write_text("0.1 0.2\n0.3 x\n")
    res = _run("kinematics", PTU, "--q-file", str(bad))
    assert res.exit_code == 1
    assert res.stderr.strip() == f"cgavs: error: {bad}: line 2: not a number in '0.3 x'"
    res = _run("kinematics", str(tmp_path / "missing.yaml"))
    assert res.exit_code == 1 and "no such file" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_export_converts_urdf_to_axis_yaml(tmp_path):
    urdf = str(ROOT / "tests" / "data" / "robots" / "panda.urdf")
    out = tmp_path / "panda_axes.yaml"
    res = _run("kinematics", urdf, "--tip-link", "panda_link8", "--export", str(out), "--quiet",
               "-o", str(tmp_path / "k.txt"))
    assert res.exit_code == 0, res.output
    converted = load_model(out)
    q = np.random.default_rng(0).uniform(-2, 2, (20, 7))
    assert np.abs(forward(converted, q).T - forward(load_model(PANDA), q).T).max() < 1e-12
    assert np.allclose(converted.q_upper, load_model(PANDA).q_upper)
