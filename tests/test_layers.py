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


def _names(source: str, package: list[str]) -> list[str]:
    """Absolute names of everything ``source`` (a module of ``package``) imports: ``import a.b``,
    ``from a import b`` (as ``a`` and ``a.b``), relative imports resolved against ``package``."""
    names = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            names.append(module)
            names += [f"{module}.{a.name}" for a in node.names]
    return names


def _imports(path: Path) -> list[str]:
    package = list(path.relative_to(ROOT.parent).parts[:-1])  # cgavs/vision/x.py -> cgavs.vision
    return _names(path.read_text(encoding="utf-8"), package)


@pytest.mark.parametrize("package", CORE)
def test_core_does_not_import_upper_layers(package: str) -> None:
    bad = []
    for path in sorted((ROOT / package).rglob("*.py")):
        for name in _imports(path):
            if any(name == u or name.startswith(u + ".") for u in UPPER):
                bad.append(f"{path.relative_to(ROOT.parent)}: {name}")
    assert not bad, bad


def test_the_check_sees_imports() -> None:
    """The parser finds upper-layer imports in all their spellings (the test can fail)."""
    src = "from cgavs import io\nfrom ..pipelines import estimate\nimport cgavs.cli\nfrom . import lens\n"
    names = _names(src, ["cgavs", "vision"])
    assert {"cgavs.io", "cgavs.pipelines.estimate", "cgavs.cli", "cgavs.vision.lens"} <= set(names)
    assert any(n.startswith("cgavs.io") for n in _imports(ROOT / "pipelines" / "estimate.py"))
