"""The README's two commands exist and CI runs exactly the README's test command."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_blocks() -> list[str]:
    text = (ROOT / "README.md").read_text()
    return [b.strip() for b in re.findall(r"```bash\n(.*?)```", text, flags=re.S)]


def test_readme_starts_with_two_commands():
    blocks = _readme_blocks()
    assert len(blocks) >= 2
    assert "sample_data" in blocks[0] or "cgavs" in blocks[0]
    assert "pytest" in blocks[1]


def test_ci_runs_the_readme_test_command():
    test_command = _readme_blocks()[1]
    ci = (ROOT / ".ci" / "run").read_text()
    assert test_command in ci
