"""The equation index of docs/design.md §18 says what is true: it lists every numbered equation of
the paper once, in order; every function it names imports and cites that equation in its docstring;
every row without an implementation says why; and every equation that a docstring of the package
cites is in the index."""

from __future__ import annotations

import ast
import importlib
import inspect
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DESIGN = REPO / "docs" / "design.md"
PACKAGES = ("fxt_offboard", "sitl")

#: how many numbered equations each chapter of the paper has: (2.1)-(2.15), (3.1)-(3.79), (4.1)
PAPER_EQUATIONS = {2: 15, 3: 79, 4: 1}

_HEADING = re.compile(r"^## \d+\. Equation index\s*$")
_EQ_CELL = re.compile(r"\((\d)\.(\d+)\)")
_PATHS_CELL = re.compile(r"`[A-Za-z_][\w.]*`(?:, `[A-Za-z_][\w.]*`)*")
_CITE = re.compile(r"\((\d)\.(\d+)\)")
_RANGE = re.compile(r"\((\d)\.(\d+)\)\s*(?:-|–|—|to)\s*\((\d)\.(\d+)\)")
_REASON = re.compile(r"\banalysis only\b|\bnot implemented\b")
_DEVIATION = re.compile(r"\bD(\d+)\b")


@dataclass(frozen=True)
class Row:
    """One row of the index: the equation (``"3.4"``), what it is, the dotted paths, the note."""

    eq: str
    what: str
    paths: tuple[str, ...]
    note: str
    line: int


def cited(text: str | None) -> set[str]:
    """The equation numbers a text cites, ``"3.4"`` for ``(3.4)``; a range ``(3.7)-(3.10)`` cites
    every equation from the first to the last."""
    if not text:
        return set()
    out = {f"{c}.{n}" for c, n in _CITE.findall(text)}
    for c0, n0, c1, n1 in _RANGE.findall(text):
        if c0 == c1 and int(n0) <= int(n1):
            out.update(f"{c0}.{n}" for n in range(int(n0), int(n1) + 1))
    return out


def _section(lines: list[str]) -> list[tuple[int, str]]:
    """(line number, text) of the index section: from its heading to the next ``## `` heading."""
    start = next((i for i, ln in enumerate(lines) if _HEADING.match(ln)), None)
    if start is None:
        return []
    out = []
    for i in range(start + 1, len(lines)):
        if lines[i].startswith("## "):
            break
        out.append((i + 1, lines[i]))
    return out


def parse_index(text: str) -> tuple[list[Row], list[str]]:
    """The rows of the index table and the problems found in its form."""
    section = _section(text.splitlines())
    if not section:
        return [], ["docs/design.md has no section '## N. Equation index'"]
    table = [(n, ln) for n, ln in section if ln.startswith("|")]
    if len(table) < 3:
        return [], ["the equation index has no table rows"]
    rows, problems = [], []
    for n, ln in table[2:]:  # after the header and the separator
        cells = [c.strip() for c in ln.strip().strip("|").split("|")]
        if len(cells) != 4:
            problems.append(f"docs/design.md:{n}: {len(cells)} cells instead of 4 "
                            f"(eq. | what it is | implemented by | note; no '|' inside a cell): {ln}")
            continue
        eq_cell, what, impl, note = cells
        m = _EQ_CELL.fullmatch(eq_cell)
        if not m:
            problems.append(f"docs/design.md:{n}: the first cell {eq_cell!r} is not an equation number like (3.4)")
            continue
        eq = f"{m.group(1)}.{m.group(2)}"
        if impl == "-":
            paths: tuple[str, ...] = ()
        elif _PATHS_CELL.fullmatch(impl):
            paths = tuple(re.findall(r"`([\w.]+)`", impl))
        else:
            problems.append(f"docs/design.md:{n}: ({eq}) 'implemented by' must be '-' or dotted paths in "
                            f"backticks separated by ', ', not {impl!r}")
            continue
        if not what:
            problems.append(f"docs/design.md:{n}: ({eq}) says nothing in 'what it is'")
        rows.append(Row(eq, what, paths, note, n))
    return rows, problems


ROWS, PROBLEMS = parse_index(DESIGN.read_text())
INDEXED = {r.eq for r in ROWS}


def resolve(path: str):
    """The object a dotted path names: the longest importable module prefix, then attributes."""
    parts = path.split(".")
    for i in range(len(parts), 0, -1):
        mod = ".".join(parts[:i])
        try:
            obj = importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name and (mod == exc.name or mod.startswith(exc.name + ".")):
                continue  # not a module: an attribute of a shorter prefix
            raise
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(f"no module in {path!r}")


def _plain(obj):
    """The Python function behind a compiled core (``py_func``/``__wrapped__``), else the object."""
    return getattr(obj, "py_func", None) or getattr(obj, "__wrapped__", None) or obj


def docstrings(obj) -> str:
    """The docstring of a function or compiled core; for a class, its own and its methods'."""
    obj = _plain(obj)
    docs = [inspect.getdoc(obj) or ""]
    if inspect.isclass(obj):
        for member in vars(obj).values():
            if isinstance(member, (staticmethod, classmethod)):
                member = member.__func__
            elif isinstance(member, property):
                member = member.fget
            if inspect.isfunction(member):
                docs.append(inspect.getdoc(member) or "")
    return "\n".join(docs)


def _pairs() -> list:
    return [pytest.param(row.eq, path, id=f"({row.eq})-{path}") for row in ROWS for path in row.paths]


def _key(eq: str) -> tuple[int, int]:
    c, n = eq.split(".")
    return int(c), int(n)


def test_the_index_is_well_formed():
    assert not PROBLEMS, "docs/design.md §18 (equation index):\n" + "\n".join(PROBLEMS)


def test_the_index_lists_every_numbered_equation_of_the_paper_once_in_order():
    expected = [f"{c}.{n}" for c, count in PAPER_EQUATIONS.items() for n in range(1, count + 1)]
    got = [r.eq for r in ROWS]
    missing = [f"({e})" for e in expected if e not in got]
    extra = [f"({e})" for e in got if e not in expected]
    twice = sorted({f"({e})" for e in got if got.count(e) > 1}, key=lambda s: _key(s.strip("()")))
    assert not (missing or extra or twice), (f"equation index: missing {missing}, not in the paper {extra}, "
                                             f"listed more than once {twice}")
    assert got == expected, "equation index: the rows are not in the paper's order"


@pytest.mark.parametrize(("eq", "path"), _pairs())
def test_every_indexed_path_names_a_real_function_or_class(eq, path):
    try:
        obj = resolve(path)
    except (ImportError, AttributeError) as exc:
        pytest.fail(f"({eq}): the index names {path}, which does not resolve: {exc!r}")
    plain = _plain(obj)
    assert inspect.isfunction(plain) or inspect.isclass(plain), (
        f"({eq}): the index names {path}, which is a {type(obj).__name__}, not a function or class")


@pytest.mark.parametrize(("eq", "path"), _pairs())
def test_every_indexed_function_cites_its_equation_in_its_docstring(eq, path):
    try:
        obj = resolve(path)
    except (ImportError, AttributeError):
        pytest.fail(f"({eq}): the index names {path}, which does not resolve")
    found = cited(docstrings(obj))
    assert eq in found, (f"({eq}): the index says {path} implements ({eq}), but its docstring does not cite it "
                         f"(it cites {', '.join(f'({e})' for e in sorted(found, key=_key)) or 'no equation'})")


def test_every_row_without_an_implementation_says_why():
    bad = [f"docs/design.md:{r.line}: ({r.eq}) names no function and its note {r.note!r} gives no reason "
           f"('analysis only ...' or 'not implemented ...')"
           for r in ROWS if not r.paths and not _REASON.search(r.note)]
    assert not bad, "\n".join(bad)


def test_every_deviation_the_index_names_exists():
    text = DESIGN.read_text()
    deviations = set(re.findall(r"^\| D(\d+) \|", text, flags=re.MULTILINE))
    assert deviations, "docs/design.md §15 has no deviation table"
    bad = [f"docs/design.md:{r.line}: ({r.eq}) names deviation D{d}, which §15 does not list"
           for r in ROWS for d in _DEVIATION.findall(f"{r.what} {r.note}") if d not in deviations]
    assert not bad, "\n".join(bad)


def package_citations() -> list[tuple[str, str]]:
    """(where, equation) for every equation cited in a module, class or function docstring of the package."""
    out = []
    for pkg in PACKAGES:
        for path in sorted((REPO / pkg).rglob("*.py")):
            tree = ast.parse(path.read_text(), filename=str(path))
            rel = path.relative_to(REPO)
            for node in ast.walk(tree):
                if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                    name = getattr(node, "name", "<module>")
                    line = getattr(node, "lineno", 1)
                    out.extend((f"{rel}:{line} {name}", eq) for eq in sorted(cited(ast.get_docstring(node)), key=_key))
    return out


def test_every_equation_a_docstring_cites_is_in_the_index():
    citations = package_citations()
    assert citations, "no docstring of the package cites an equation: the scan is broken"
    bad = [f"{where} cites ({eq}), which the equation index (docs/design.md §18) does not list"
           for where, eq in citations if eq not in INDEXED]
    assert not bad, "\n".join(bad)


def test_citations_are_read_with_their_ranges():
    assert cited("observers (3.7)-(3.10), (3.52)–(3.55); (2.2)/(2.4) and eq. (2.1)") == {
        "3.7", "3.8", "3.9", "3.10", "3.52", "3.53", "3.54", "3.55", "2.2", "2.4", "2.1"}
    assert cited("docs/design.md §7.2 and deviation D2") == set()
