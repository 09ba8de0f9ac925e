"""The floors of the house (pyproject.toml [tool.importlinter], README "Floors"): every contract holds,
and a contract that is broken makes this test fail."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
_LINT = [sys.executable, "-c", "from importlinter.cli import lint_imports_command; lint_imports_command()",
         "--no-cache"]


def _lint(root: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(root)}
    return subprocess.run(_LINT, cwd=root, env=env, capture_output=True, text=True, timeout=120)


def test_every_import_contract_is_kept():
    # When import-linter checks the package against the contracts in pyproject.toml
    r = _lint(REPO)
    # Then every contract is kept
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "0 broken" in r.stdout


@pytest.mark.parametrize("module, line, contract", [
    ("fxt_offboard/control/sig.py", "import pymavlink", "laws are pure"),
    ("fxt_offboard/plant/dynamics.py", "import time", "laws are pure"),
    ("sitl/autopilot/streams.py", "import fxt_offboard.offboard.client", "SITL imports nothing"),
    ("fxt_offboard/analysis/metrics.py", "import sitl.autopilot.server", "campaigns never import"),
    ("fxt_offboard/base/frames.py", "import fxt_offboard.mission", "Floors"),
    ("sitl/autopilot/server.py", "import fxt_offboard.mission", "SITL imports nothing"),
    ("fxt_offboard/plant/dynamics.py", "import fxt_offboard.mission", "Floors"),
    ("fxt_offboard/analysis/metrics.py", "import fxt_offboard.analysis.report", "No cycles"),
])
def test_a_deliberate_violation_breaks_a_contract(tmp_path, module, line, contract):
    # Given a copy of the package where one module imports across a floor it must not cross
    for d in ("fxt_offboard", "sitl"):
        shutil.copytree(REPO / d, tmp_path / d, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", tmp_path / "pyproject.toml")
    target = tmp_path / module
    target.write_text(target.read_text() + f"\n{line}  # deliberate violation\n")
    # When import-linter checks the copy
    r = _lint(tmp_path)
    # Then it fails, naming the broken contract
    assert r.returncode != 0, r.stdout[-2000:]
    broken = r.stdout.split("Broken contracts", 1)[-1]
    assert contract in broken, r.stdout[-3000:]
