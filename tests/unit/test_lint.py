"""The linters of pyproject.toml hold on the whole tree: ruff's rule set ([tool.ruff]) and mypy
([tool.mypy]: strict on the laws, the plant and the base floor), so a finding fails the suite and
CI (the README's test command runs this file)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _tool(name: str) -> str:
    path = shutil.which(name, path=str(Path(sys.executable).parent)) or shutil.which(name)
    if path is None:
        pytest.fail(f"{name} is not installed: it comes with the test extra (pip install -e '.[test]')")
    return path


def test_ruff_finds_nothing():
    r = subprocess.run([_tool("ruff"), "check", "--no-cache", "--output-format", "concise", "."], cwd=REPO,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_mypy_finds_nothing(tmp_path):
    r = subprocess.run([_tool("mypy"), "--cache-dir", str(tmp_path / "mypy")], cwd=REPO, capture_output=True,
                       text=True, timeout=540)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert "Success: no issues found" in r.stdout


def test_the_commit_hook_runs_the_same_linters():
    # .pre-commit-config.yaml: local hooks running the two commands above, from the project's venv
    text = (REPO / ".pre-commit-config.yaml").read_text()
    entries = [line.split(":", 1)[1].strip() for line in text.splitlines() if line.strip().startswith("entry:")]
    assert entries == ["ruff check --force-exclude", "mypy"]
    assert text.count("language: system") == 2 and "pass_filenames: false" in text
