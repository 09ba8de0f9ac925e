"""Strict TOML -> frozen dataclass loading shared by airframes, gain profiles and missions.

Every field of a config dataclass may carry metadata:

``unit``   documentation only (shown in error messages),
``min`` / ``max``   inclusive bounds, ``gt`` / ``lt`` exclusive bounds,
``choices``   allowed strings,
``length``   required length of a vector (tuple) field.

Unknown keys, missing keys, wrong types, non-finite numbers and out-of-range values all raise
:class:`ConfigError`, whose message names the file, the dotted key and what was expected.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import re
import tomllib
import types
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")

__all__ = ["ConfigError", "did_you_mean", "not_found", "no_such_file", "field", "from_table", "load_toml",
           "check_keys", "to_table", "check_fields", "out_of_range", "replaced", "split_keys"]


class ConfigError(ValueError):
    """A configuration or mission file does not match its schema."""

    def __init__(self, source: str, key: str, expected: str, got: Any = dataclasses.MISSING, hint: str = ""):
        self.source = source
        self.key = key
        self.expected = expected
        where = f"{source}: " if source else ""
        key_txt = f"key '{key}'" if key else "file"
        msg = f"{where}{key_txt}: expected {expected}"
        if got is not dataclasses.MISSING:
            shown = repr(got)
            msg += f", got {shown if len(shown) <= GOT_CHARS else shown[:GOT_CHARS - 3] + '...'}"
        if hint:
            msg += f"; {hint}"
        super().__init__(msg)


#: the longest value a ConfigError repeats back (a hostile file's megabyte string stays one line)
GOT_CHARS = 40


def no_such_file(path: str | os.PathLike[str], what: str) -> ConfigError:
    """``PATH: no such WHAT`` (``what``: "tlog file", "TOML file"; the path whole, as given)."""
    exc = ConfigError(str(path), "", f"an existing {what}", "no such file")
    exc.args = (f"{path}: no such {what}",)
    return exc


def not_found(kind: str, name: str, choices: Iterable[str]) -> ConfigError:
    """``no KIND file or bundled name 'NAME'``, with the closest bundled name, or the bundled names
    when they fit (an error is one line of at most 100 columns; ``--help`` lists them all)."""
    names = list(choices)
    stem = name[:-5] if name.endswith(".toml") else name
    hint = did_you_mean(stem, names)
    shown = name if len(name) <= 24 else name[:21] + "..."
    msg = f"no {kind} file or bundled name '{shown}'"
    listed = f": {', '.join(names)}"
    msg += f"; {hint}" if hint else (listed if len(msg + listed) <= 76 else " (--help lists them)")
    exc = ConfigError(name, "", f"a {kind} file or a bundled {kind}", "no such file", hint=hint)
    exc.args = (msg,)
    return exc


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """``did you mean 'x'?`` for the closest of ``choices`` to a mistyped ``name`` (``difflib``'s
    ratio at least 0.6), or "" when none is close."""
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f"did you mean '{close[0]}'?" if close else ""


def field(default: Any = dataclasses.MISSING, *, unit: str = "", doc: str = "", **checks: Any) -> Any:
    """A dataclass field with unit and range metadata (see module docstring)."""
    meta = {"unit": unit, "doc": doc, **checks}
    if isinstance(default, (list, dict, set)):
        raise TypeError("mutable defaults are not allowed in frozen configs")
    return dataclasses.field(default=default, metadata=meta)


#: the largest configuration file read [bytes] (a mission of 100,000 reference steps is about 7 MB)
MAX_TOML_BYTES = 16 * 1024 * 1024


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; unreadable, malformed, oversized (over :data:`MAX_TOML_BYTES`) or too deeply
    nested files become a ConfigError naming the file, before the text is read or parsed further."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            if size > MAX_TOML_BYTES:
                raise ConfigError(str(p), "", f"a TOML file of at most {MAX_TOML_BYTES // 2**20} MiB",
                                  f"{size / 2**20:.0f} MiB")
            return tomllib.load(fh)
    except RecursionError:  # (tomllib parses nested arrays and inline tables recursively)
        raise ConfigError(str(p), "", "TOML nested a few hundred levels at most", "deeper nesting") from None
    except FileNotFoundError:
        raise no_such_file(p, "TOML file") from None
    except IsADirectoryError:
        raise ConfigError(str(p), "", "a TOML file", "a directory") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(str(p), "", "UTF-8 TOML text", f"undecodable bytes ({exc.reason})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(p), "", "valid TOML", f"syntax error: {exc}") from None
    except OSError as exc:
        raise ConfigError(str(p), "", "a readable file", exc.strerror) from None


def check_keys(table: Mapping[str, Any], allowed: set[str] | frozenset[str], source: str, prefix: str) -> None:
    """Reject keys not in ``allowed`` (typos must never be silently ignored)."""
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ConfigError(source, _join(prefix, unknown[0]), f"one of {sorted(allowed)}", "unknown key")


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _describe(meta: Mapping[str, Any], base: str) -> str:
    parts = [base]
    if "choices" in meta:
        parts = [f"one of {list(meta['choices'])}"]
    if "min" in meta:
        parts.append(f">= {meta['min']}")
    if "gt" in meta:
        parts.append(f"> {meta['gt']}")
    if "max" in meta:
        parts.append(f"<= {meta['max']}")
    if "lt" in meta:
        parts.append(f"< {meta['lt']}")
    if meta.get("unit"):
        parts.append(f"[{meta['unit']}]")
    return " ".join(parts)


def out_of_range(x: float, meta: Mapping[str, Any]) -> bool:
    """Whether ``x`` violates the ``min``/``max`` (inclusive) or ``gt``/``lt`` (exclusive) bounds."""
    return bool(
        ("min" in meta and x < meta["min"])
        or ("max" in meta and x > meta["max"])
        or ("gt" in meta and not x > meta["gt"])
        or ("lt" in meta and not x < meta["lt"])
    )


def _check_range(x: float, meta: Mapping[str, Any], source: str, key: str, base: str) -> None:
    if out_of_range(x, meta):
        raise ConfigError(source, key, _describe(meta, base), x)


def check_fields(obj: Any) -> None:
    """Range-check a numeric config dataclass against its :func:`field` metadata (``__post_init__``).

    Honours ``min``/``max``/``gt``/``lt`` on every number, element-wise on tuples, and ``length``;
    ``None`` is accepted for optional fields; non-finite numbers are rejected unless an explicit upper
    bound admits them. Raises ``ValueError`` naming the field, so building a dataclass directly is as
    strict as loading it from TOML with :func:`from_table`.
    """
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if v is None:
            continue
        meta = f.metadata
        values = v if isinstance(v, tuple) else (v,)
        want = meta.get("length")
        if want is not None and len(values) != want:
            raise ValueError(f"{f.name}: expected {want} values, got {v!r}")
        for x in values:
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise ValueError(f"{f.name}: expected numbers, got {v!r}")
            if math.isnan(x) or (math.isinf(x) and "max" not in meta and "lt" not in meta):
                raise ValueError(f"{f.name}: expected finite numbers, got {v!r}")
            if out_of_range(x, meta):
                lim = ", ".join(f"{k} {meta[k]}" for k in ("min", "gt", "max", "lt") if k in meta)
                unit = f" [{meta['unit']}]" if meta.get("unit") else ""
                raise ValueError(f"{f.name}: expected {lim}{unit}, got {v!r}")


def _number(v: Any, meta: Mapping[str, Any], source: str, key: str, want_int: bool) -> float | int:
    base = "an integer" if want_int else "a number"
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(source, key, _describe(meta, base), v)
    if want_int:
        if isinstance(v, float):
            if not v.is_integer():
                raise ConfigError(source, key, _describe(meta, base), v)
            v = int(v)
    else:
        try:
            v = float(v)
        except OverflowError:
            raise ConfigError(source, key, _describe(meta, "a finite number"),
                              "an integer too large for a float") from None
        if not math.isfinite(v):
            raise ConfigError(source, key, _describe(meta, "a finite number"), v)
    _check_range(v, meta, source, key, base)
    return v


def _convert(tp: Any, v: Any, meta: Mapping[str, Any], source: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if v is None:
            return None
        return _convert(args[0], v, meta, source, key)
    if dataclasses.is_dataclass(tp):
        if not isinstance(v, Mapping):
            raise ConfigError(source, key, "a table", v)
        return from_table(tp, v, source, key)  # type: ignore[arg-type]  # tp: the dataclass itself, a class
    if tp is bool:
        if not isinstance(v, bool):
            raise ConfigError(source, key, "true or false", v)
        return v
    if tp is float or tp is int:
        return _number(v, meta, source, key, tp is int)
    if tp is str:
        if not isinstance(v, str):
            raise ConfigError(source, key, _describe(meta, "a string"), v)
        if "choices" in meta and v not in meta["choices"]:
            raise ConfigError(source, key, _describe(meta, "a string"), v)
        return v
    if origin is tuple:
        args = typing.get_args(tp)  # type: ignore[assignment]  # a tuple's item types (a list above)
        if not isinstance(v, (list, tuple)):
            raise ConfigError(source, key, f"an array{_len_txt(meta, tuple(args))}", v)
        if len(args) == 2 and args[1] is Ellipsis:
            item_t = args[0]
            want = meta.get("length")
            if want is not None and len(v) != want:
                raise ConfigError(source, key, f"an array of {want} values", v)
            return tuple(_convert(item_t, x, meta, source, f"{key}[{i}]") for i, x in enumerate(v))
        if len(v) != len(args):
            raise ConfigError(source, key, f"an array of {len(args)} values", v)
        return tuple(_convert(a, x, meta, source, f"{key}[{i}]") for i, (a, x) in enumerate(zip(args, v)))
    raise TypeError(f"unsupported config field type {tp!r} for {key}")


def _len_txt(meta: Mapping[str, Any], args: tuple[Any, ...]) -> str:
    if "length" in meta:
        return f" of {meta['length']} values"
    if args and args[-1] is not Ellipsis:
        return f" of {len(args)} values"
    return ""


def from_table(cls: type[T], table: Mapping[str, Any], source: str = "", prefix: str = "") -> T:
    """Build the frozen dataclass ``cls`` from a TOML table, strictly."""
    if not isinstance(table, Mapping):
        raise ConfigError(source, prefix, "a table", table)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]  # cls: a dataclass
    check_keys(table, set(fields), source, prefix)
    kwargs = {}
    for name, f in fields.items():
        key = _join(prefix, name)
        if name not in table:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(source, key, _describe(f.metadata, "a value"), "missing key")
            continue
        kwargs[name] = _convert(hints[name], table[name], f.metadata, source, key)
    try:
        return cls(**kwargs)
    except ValueError as exc:  # cross-field checks in __post_init__
        raise ConfigError(source, prefix or cls.__name__, str(exc)) from None


_PATH_PART = re.compile(r"([A-Za-z_]\w*)((?:\[\d+\])*)$")


def _path(key: str, source: str) -> list[str | int]:
    parts: list[str | int] = []
    for part in key.split("."):
        m = _PATH_PART.match(part)
        if m is None:
            raise ConfigError(source, key,
                              "a dotted key such as 'scenario.mass_scale' or 'scenario.disturbances[0].scale'",
                              "malformed key")
        parts.append(m.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return parts


def _convert_any(tp: Any, v: Any, meta: Mapping[str, Any], source: str, key: str) -> Any:
    """:func:`_convert`, trying each member of a union (``float | Vec3``) in turn."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType) and v is not None:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        for a in args[:-1]:
            try:
                return _convert(a, v, meta, source, key)
            except ConfigError:
                continue
        return _convert(args[-1], v, meta, source, key)
    return _convert(tp, v, meta, source, key)


def _replace_at(obj: Any, path: list[str | int], value: Any, source: str, key: str) -> Any:
    head, rest = path[0], path[1:]
    if isinstance(head, int):
        if not isinstance(obj, tuple) or not rest:
            raise ConfigError(source, key, "an index into an array of tables", head)
        if not 0 <= head < len(obj):
            raise ConfigError(source, key, f"an index below {len(obj)}", head)
        return (*obj[:head], _replace_at(obj[head], rest, value, source, key), *obj[head + 1:])
    if not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        raise ConfigError(source, key, "a key of a table", head)
    fields = {f.name: f for f in dataclasses.fields(obj) if f.init}
    if head not in fields:
        raise ConfigError(source, key, f"one of {sorted(fields)}", "unknown key")
    if rest:
        new = _replace_at(getattr(obj, head), rest, value, source, key)
    else:
        new = _convert_any(typing.get_type_hints(type(obj))[head], value, fields[head].metadata, source, key)
    try:
        return dataclasses.replace(obj, **{head: new})
    except ConfigError:
        raise
    except ValueError as exc:  # cross-field checks in __post_init__
        raise ConfigError(source, key, str(exc)) from None


def replaced(obj: T, overrides: Mapping[str, Any], source: str = "") -> T:
    """A copy of the frozen dataclass ``obj`` with each dotted key of ``overrides`` set
    (``"scenario.mass_scale"``, ``"scenario.disturbances[0].scale"``, ``"afxtdobc.position.k1"``),
    every value converted and checked as its TOML key is; an unknown key, a wrong type or an
    out-of-range value raises :class:`ConfigError` naming the key."""
    for key, value in overrides.items():
        obj = _replace_at(obj, _path(key, source), value, source, key)
    return obj


def split_keys(overrides: Mapping[str, Any], heads: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """Dotted keys by their first part: ``{"mission.duration": 5}`` with heads ``("mission",
    "profile")`` is ``{"mission": {"duration": 5}, "profile": {}}``; a key under none of ``heads``
    raises :class:`ConfigError` naming it."""
    out: dict[str, dict[str, Any]] = {h: {} for h in heads}
    for key, value in overrides.items():
        head, _, rest = key.partition(".")
        if head not in out or not rest:
            raise ConfigError("", key, f"a key under {' or '.join(repr(h + '.') for h in heads)}", "unknown key")
        out[head][rest] = value
    return out


def to_table(obj: Any) -> Any:
    """Dataclass -> plain dict/list tree (for JSON output and round trips)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_table(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [to_table(x) for x in obj]
    return obj
