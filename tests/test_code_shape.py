"""The code's prose stays short: no string literal in bench/ or methods/ over 600 characters but docstrings, and no
docstring over 2,000; the report's fixed texts live in bench/report/templates/, a finding in the report."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LITERAL_LIMIT, DOCSTRING_LIMIT = 600, 2000


def _docstrings(tree: ast.AST) -> set[int]:
    """The ids of the string nodes that are docstrings: a module's, class's or function's first statement, and an
    attribute docstring (a string statement right after an assignment)."""
    out = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if not isinstance(body, list):
            continue
        first = body[0] if body else None
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef) and _is_str(first):
            out.add(id(first.value))
        for prev, cur in zip(body, body[1:], strict=False):
            if _is_str(cur) and isinstance(prev, ast.Assign | ast.AnnAssign):
                out.add(id(cur.value))
    return out


def _is_str(stmt) -> bool:
    return isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant) and isinstance(stmt.value.value, str)


def long_strings(source: str) -> list[tuple[int, str, int]]:
    """(line, "docstring" | "literal", length) of each string over its limit; an f-string counts its literal
    parts, adjacent literals count as one (Python joins them)."""
    tree = ast.parse(source)
    docs = _docstrings(tree)
    inner = {id(v) for node in ast.walk(tree) if isinstance(node, ast.JoinedStr) for v in node.values}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in inner:
            kind, n = ("docstring" if id(node) in docs else "literal"), len(node.value)
        elif isinstance(node, ast.JoinedStr):
            kind, n = "literal", sum(len(v.value) for v in node.values if isinstance(v, ast.Constant))
        else:
            continue
        if n > (DOCSTRING_LIMIT if kind == "docstring" else LITERAL_LIMIT):
            found.append((node.lineno, kind, n))
    return found


def test_the_scan_finds_a_long_literal_and_a_long_docstring_but_not_a_long_docstring_as_a_literal():
    text = "x" * 700
    source = f'"""{"d" * 1500}"""\nA = ("{text[:350]}" "{text[350:]}")\nB = f"{{A}}{text}"\n'
    assert [(kind, n) for _, kind, n in long_strings(source)] == [("literal", 700), ("literal", 700)]
    assert [kind for _, kind, _ in long_strings(f'def f():\n    """{"d" * 2100}"""\n')] == ["docstring"]


def test_no_long_string_in_the_code():
    found = [f"{path.relative_to(ROOT)}:{line}: {kind} of {n} characters"
             for folder in ("bench", "methods") for path in sorted((ROOT / folder).rglob("*.py"))
             for line, kind, n in long_strings(path.read_text())]
    assert not found


def test_every_template_is_used_and_fills_from_its_section():
    """Each template is read by some module (its name appears in a `template(...)` call or is built from the
    proposed method's name), and every section's explanation renders."""
    from bench.report import build

    code = "\n".join(p.read_text() for p in (ROOT / "bench").rglob("*.py"))
    for path in (ROOT / "bench" / "report" / "templates").glob("*.md"):
        assert f'"{path.stem}"' in code or path.stem.startswith("reproduction-"), path.name
    explained = [m for m in (*build.OPENING, *build.PER_PART, *build.CLOSING) if hasattr(m, "HOW_TO_READ")]
    assert sum(line.startswith("**") for line in build.how_to_read()) == len(explained) > 0


def test_no_run_layer_function_takes_more_than_six_parameters():
    """The run layer passes typed values (JobPlan, Grid, Execution, Hooks), not long parameter lists."""
    wide = []
    for path in sorted((ROOT / "bench" / "run").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                a = node.args
                n = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + bool(a.vararg) + bool(a.kwarg)
                if n > 6:
                    wide.append(f"{path.name}:{node.name} ({n})")
    assert not wide


def test_no_branch_on_a_protocol_name_outside_the_protocol_objects():
    """Code asks `bench.core.protocols` what a protocol means; a comparison of a protocol with a literal name (the
    attribute or variable called protocol, on either side) anywhere else is a branch the objects should answer."""
    found = []
    for folder in ("bench", "methods"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            if path.name == "protocols.py" and path.parent.name == "core":
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                if not isinstance(node, ast.Compare):
                    continue
                sides = [node.left, *node.comparators]
                names = {s.attr if isinstance(s, ast.Attribute) else s.id if isinstance(s, ast.Name) else None
                         for s in sides}
                literals = {s.value for s in sides if isinstance(s, ast.Constant)}
                if "protocol" in names and literals & {"paper", "fixed"}:
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not found


LOCAL_CHECKPOINT_MODULES = ("bench/stages/resumable.py", "bench/core/snapshot.py")
"""Checkpoints of unfinished local work, never committed: they may pickle whole envs."""


def test_nothing_unpickles_outside_the_local_checkpoint_modules():
    """A saved reward, a record or a results file somebody shares is read as data; only a run's own checkpoints,
    which never leave the machine, are pickles."""
    found = []
    for folder in ("bench", "methods"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if rel in LOCAL_CHECKPOINT_MODULES:
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.keyword) and node.arg == "weights_only" and \
                        isinstance(node.value, ast.Constant) and node.value.value is False:
                    found.append(f"{rel}:{node.value.lineno} weights_only=False")
                if isinstance(node, ast.Attribute) and node.attr in ("load", "loads") and \
                        isinstance(node.value, ast.Name) and node.value.id == "pickle":
                    found.append(f"{rel}:{node.lineno} pickle.{node.attr}")
    assert not found
