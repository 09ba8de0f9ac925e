"""Configuration files that would exhaust the reader are refused in one line, exit 2, before they
are parsed further (fxt_offboard/base/config.py, fxt_offboard/mission/limits.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from fxt_offboard.base.config import MAX_TOML_BYTES, ConfigError, load_toml
from fxt_offboard.cli.main import main
from fxt_offboard.mission import load_mission
from fxt_offboard.mission.limits import MAX_STEPS

pytestmark = pytest.mark.timeout(120)


def test_an_oversized_file_is_refused_before_it_is_read(tmp_path):
    big = tmp_path / "big.toml"
    with big.open("wb") as fh:  # (a sparse file: its size, not its bytes, is what is checked)
        fh.truncate(MAX_TOML_BYTES + 1)
    with pytest.raises(ConfigError, match="at most 16 MiB"):
        load_toml(big)


@pytest.mark.parametrize("text", ["a = " + "[" * 600 + "]" * 600, "a = " + "{b = " * 600 + "1" + "}" * 600])
@pytest.mark.parametrize("command", [["simulate", "{path}", "-q"], ["campaign", "{path}", "-q"],
                                     ["simulate", "hover", "--profile", "{path}", "-q"]])
def test_toml_nested_hundreds_of_levels_is_one_line(tmp_path, capsys, text, command):
    path = tmp_path / "deep.toml"
    path.write_text(text)
    rc = main([a.replace("{path}", str(path)) for a in command])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "deep.toml" in err[0] and "nested" in err[0], err


def test_a_mission_of_too_many_steps_is_refused_before_they_are_read(tmp_path):
    src = Path(load_mission("hover").source).read_text()
    head, _, _ = src.partition("[[reference.step]]")
    steps = "".join(f"[[reference.step]]\nt = {k}\npos_enu = [0.0, 0.0, 1.0]\n" for k in range(MAX_STEPS + 1))
    path = tmp_path / "many.toml"
    path.write_text(head + steps + src[src.index("[scenario]"):])
    with pytest.raises(ConfigError) as info:
        load_mission(path)
    assert info.value.key == "reference.step" and len(str(info.value)) < 200
