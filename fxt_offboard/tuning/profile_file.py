"""A tuned profile as a TOML file: every key of the profile (the base profile's values with the
tuned gains on top), headed by its provenance as comments, so that the strict profile loader
reads it like any other profile (docs/tuning.md "The tuned profiles")."""

from __future__ import annotations

import json
import math
import os
import platform
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

from fxt_offboard.base.config import replaced, to_table
from fxt_offboard.control.gains import Profile

__all__ = ["tuned_profile", "profile_toml", "write_profile", "package_versions", "rounded"]

_PACKAGES = ("fxt-offboard", "optuna", "numpy", "numba", "dask", "distributed", "scipy")


def rounded(params: Mapping[str, float], digits: int = 4) -> dict[str, float]:
    """Search parameters rounded to ``digits`` significant digits (what the file holds)."""
    return {k: float(f"{v:.{digits}g}") for k, v in params.items()}


def tuned_profile(base: Profile, name: str, description: str, gains: Mapping[str, Any]) -> Profile:
    """``base`` renamed, with ``gains`` (dotted profile keys) set, checked as a file would be."""
    return replaced(base, {"name": name, "description": description, **gains})


def package_versions() -> str:
    """The versions a result depends on, one line."""
    parts = [f"python {platform.python_version()}"]
    for p in _PACKAGES:
        try:
            parts.append(f"{p} {metadata.version(p)}")
        except metadata.PackageNotFoundError:
            parts.append(f"{p} (not installed)")
    return ", ".join(parts)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        if isinstance(v, float) and not math.isfinite(v):
            raise ValueError(f"a profile value must be finite, got {v!r}")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to a profile")


def _table(lines: list[str], prefix: str, table: Mapping[str, Any]) -> None:
    plain = {k: v for k, v in table.items() if not isinstance(v, Mapping) and v is not None}
    if plain:
        if prefix:
            lines.append(f"\n[{prefix}]")
        lines.extend(f"{k} = {_value(v)}" for k, v in plain.items())
    for k, v in table.items():
        if isinstance(v, Mapping):
            _table(lines, f"{prefix}.{k}" if prefix else k, v)


def profile_toml(profile: Profile, provenance: Mapping[str, Any]) -> str:
    """The file's text: provenance comments, then every key of ``profile``."""
    lines = [f"# {profile.description}", "# Written by fxt tune (docs/tuning.md); provenance:"]
    lines.extend(f"#   {k} = {v if isinstance(v, str) else _value(v)}".replace("\n", " ")
                 for k, v in provenance.items())
    _table(lines, "", to_table(profile))
    return "\n".join(lines) + "\n"


def write_profile(path: Path, profile: Profile, provenance: Mapping[str, Any]) -> Path:
    """Write the profile file atomically."""
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(profile_toml(profile, provenance), encoding="utf-8")
    os.replace(tmp, path)
    return path
