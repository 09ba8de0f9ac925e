"""Importing the package changes nothing global: not matplotlib's backend, not the logging
configuration, not the warnings filters (a library that a user imports into their own script or
notebook must leave these as the user set them)."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

_PROBE = textwrap.dedent("""
    import importlib, json, logging, pkgutil, sys, warnings
    import matplotlib
    matplotlib.use("svg")
    # third-party libraries first: what they change at import is theirs, not ours
    for dep in ("numpy", "scipy", "matplotlib.pyplot", "numba", "pyarrow", "pyarrow.parquet",
                "distributed", "optuna", "pymavlink.mavutil", "pyulog", "sqlalchemy"):
        importlib.import_module(dep)
    def state():
        root = logging.getLogger()
        return {"backend": matplotlib.get_backend(), "root_level": root.level,
                "root_handlers": [type(h).__name__ for h in root.handlers],
                "disabled": logging.root.manager.disable,
                "filters": [repr(f) for f in warnings.filters]}
    before = state()
    names = []
    for top in ("fxt_offboard", "sitl"):
        pkg = importlib.import_module(top)
        for m in pkgutil.walk_packages(pkg.__path__, top + "."):
            if m.name.endswith("__main__"):
                continue
            importlib.import_module(m.name)
            names.append(m.name)
    print(json.dumps({"before": before, "after": state(), "modules": len(names)}))
""")


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_importing_every_module_changes_no_global_state():
    # Given a process that chose its own matplotlib backend and logging/warnings set-up
    r = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=200)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    # When it imports every module of both packages
    assert out["modules"] > 100
    # Then its backend, logging configuration and warnings filters are as it set them
    assert out["after"]["backend"] == "svg"
    assert out["after"] == out["before"]
