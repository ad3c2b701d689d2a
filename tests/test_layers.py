"""The layers point down: commands -> pipelines -> io -> core (cga, vision, synth, robot,
control). A core module never imports cgavs.io, cgavs.pipelines, cgavs.commands or cgavs.cli,
not even for type checking (checked on the source, so it holds for every import path)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "cgavs"
CORE = ("cga", "vision", "synth", "robot", "control")
UPPER = ("cgavs.io", "cgavs.pipelines", "cgavs.commands", "cgavs.cli")


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
    return names


@pytest.mark.parametrize("package", CORE)
def test_core_does_not_import_upper_layers(package: str) -> None:
    bad = []
    for path in sorted((ROOT / package).rglob("*.py")):
        for name in _imports(path):
            if any(name == u or name.startswith(u + ".") for u in UPPER):
                bad.append(f"{path.relative_to(ROOT.parent)}: {name}")
    assert not bad, bad


def test_the_check_sees_imports() -> None:
    """The parser finds an upper-layer import where there is one (the test can fail)."""
    assert "cgavs.io.calibration" in _imports(ROOT / "pipelines" / "estimate.py") or any(
        n.startswith("cgavs.io") for n in _imports(ROOT / "pipelines" / "estimate.py"))
