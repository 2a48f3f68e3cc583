"""README's Python examples run as written (and its method example registers)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import methods

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


@pytest.fixture
def registry(monkeypatch):
    """The README's method registers into a copy of the registry, which the other tests never see."""
    methods.available()
    monkeypatch.setattr(methods, "_REGISTRY", dict(methods._REGISTRY))
    return methods._REGISTRY


def test_readme_has_python_examples():
    assert _python_blocks()


@pytest.mark.parametrize("block", range(len(_python_blocks())))
def test_readme_example_runs(registry, block):
    before = set(registry)
    exec(compile(_python_blocks()[block], f"README.md python block {block}", "exec"), {})
    added = set(registry) - before
    if "@register" in _python_blocks()[block]:
        assert added == {"my-method"}
        assert methods.get_method("my-method").config_cls().lr == 1e-3
