"""`bench table`: the runs the report counts as tidy rows, normalised as the report normalises, and the same numbers
as REPORT.md's Table 1 (which is printed from the same frame)."""

from __future__ import annotations

import io
import json
import re
from pathlib import Path

import pandas as pd
import pytest
from fakes import write_record
from typer.testing import CliRunner

from bench.cli import app

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


def _table(results: Path, *args: str) -> pd.DataFrame:
    res = runner.invoke(app, ["table", "--results", str(results), *args])
    assert res.exit_code == 0, res.output
    return pd.read_csv(io.StringIO(res.stdout))


def _grid(root: Path) -> None:
    """CartPole under `fixed`: expert 100 and 120 (mean 110), random 10; bc 60 and 35; one `paper` run apart, whose
    own references (expert 200, random 0) normalise it."""
    for seed, expert, bc in ((0, 100.0, 60.0), (1, 120.0, 35.0)):
        for method, mean in (("expert", expert), ("random", 10.0), ("bc", bc)):
            write_record(root / "runs" / method / "CartPole-v1" / "quick" / f"seed{seed}-f", method, "CartPole-v1",
                         seed, mean, protocol="fixed")
    for method, mean in (("expert", 200.0), ("random", 0.0), ("bc", 50.0)):
        write_record(root / "runs" / method / "CartPole-v1" / "quick" / "seed0-p", method, "CartPole-v1", 0, mean,
                     protocol="paper")


def test_each_run_is_a_row_normalised_by_the_references_of_its_own_protocol(tmp_path):
    _grid(tmp_path)
    frame = _table(tmp_path)
    assert len(frame) == 9
    fixed = frame[(frame.method == "bc") & (frame.protocol == "fixed")].set_index("seed")
    assert fixed.normalised.to_dict() == pytest.approx({0: 0.5, 1: 0.25})  # (60 − 10) / (110 − 10), (35 − 10) / 100
    assert set(fixed.expert_return) == {110.0} and set(fixed.random_return) == {10.0}
    paper = frame[(frame.method == "bc") & (frame.protocol == "paper")]
    assert paper.normalised.tolist() == pytest.approx([0.25])
    assert set(frame.role) == {"reference", "method"}
    assert fixed.run_dir[0] == "runs/bc/CartPole-v1/quick/seed0-f"


def test_filters_and_json_lines_give_the_same_rows(tmp_path):
    _grid(tmp_path)
    fixed = _table(tmp_path, "--protocol", "fixed", "--budget", "quick")
    assert set(fixed.protocol) == {"fixed"} and len(fixed) == 6
    res = runner.invoke(app, ["table", "--results", str(tmp_path), "--protocol", "fixed", "--json"])
    rows = [json.loads(line) for line in res.stdout.splitlines()]
    assert [r["true_return"] for r in rows] == fixed.true_return.tolist()


@pytest.mark.parametrize("args", [["--budget", "huge"], ["--protocol", "seals"], ["--results", "/nonexistent/x"]])
def test_a_bad_option_gets_one_line_and_exit_2(tmp_path, args):
    res = runner.invoke(app, ["table", *(["--results", str(tmp_path)] if "--results" not in args else []), *args])
    assert res.exit_code == 2
    assert len(res.stderr.strip().splitlines()) == 1 and res.stderr.startswith("bench: error:")


def _report_cell(section: str, method: str, env: str) -> str:
    """A Table 1 cell of the committed REPORT.md."""
    table = section.split("### Table 1")[1].split("\n\n")[1].splitlines()
    envs = [c.strip() for c in table[0].strip("|").split("|")][1::2]
    row = next(r for r in table if r.startswith(f"| {method} |"))
    return [c.strip() for c in row.strip("|").split("|")][1::2][envs.index(env)]


@pytest.mark.parametrize("method,env", [("bc", "Hopper-v5"), ("gail", "CartPole-v1"), ("airl", "Walker2d-v5")])
def test_the_export_of_the_committed_results_matches_report_table_1(method, env):
    text = (ROOT / "REPORT.md").read_text()
    section = text.split("## Budget `quick`, protocol `fixed`")[1].split("\n## ")[0]
    frame = _table(ROOT / "results", "--budget", "quick", "--protocol", "fixed")
    runs = frame[(frame.method == method) & (frame.env == env)]
    cell = _report_cell(section, method, env)
    mean, std, n = re.match(r"(-?[\d.]+) ± ([\d.]+) \(n=(\d+)×", cell).groups()
    assert float(mean) == pytest.approx(runs.true_return.mean(), abs=0.005)
    assert float(std) == pytest.approx(runs.true_return.std(ddof=0), abs=0.005)
    assert int(n) == len(runs) == 3
