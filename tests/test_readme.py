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


def test_readme_is_short_links_every_doc_and_its_headline_is_the_reports():
    """≤ 150 lines, every docs/*.md linked, table cells ≤ 120 characters, and each interval the headline quotes
    printed in REPORT.md's Findings (so the two cannot drift apart silently)."""
    text = README.read_text()
    assert len(text.splitlines()) <= 150
    docs = README.parent / "docs"
    assert {p.name for p in docs.glob("*.md")} <= set(re.findall(r"\(docs/([\w.-]+\.md)\)", text))
    cells = [c for line in text.splitlines() if line.startswith("|") for c in line.strip("|").split("|")]
    assert cells and max(len(c.strip()) for c in cells) <= 120
    headline = text.split("## The headline")[1].split("\n## ")[0]
    quoted = re.findall(r"\d+\.\d\d \[-?\d+\.\d\d, -?\d+\.\d\d\]", headline)
    findings = (README.parent / "REPORT.md").read_text().split("## Findings")[1].split("## How to read")[0]
    assert quoted and all(q in " ".join(findings.split()) for q in quoted)
