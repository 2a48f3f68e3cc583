"""The committed results: every record loads, and every record's directory name recomputes to the run key the
code gives it today, so a fresh clone reruns nothing it has (records a later one supersedes, and records made at
other shared settings than their budget's today — REPORT.md's "Records at other settings" — excepted)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from bench.core.config import load_budget
from bench.report.records import collect
from bench.run.inputs import Inputs, Job, env_spec
from bench.run.keys import plan_job, reference_dir
from bench.run.record import RunRecord
from bench.run.saved_rewards import saved_reward_dir
from bench.stages.experts import expert_key

RESULTS = Path(__file__).resolve().parents[1] / "results"


class _Transitions:
    """Stands in for a demonstrations file the repository does not keep (paper-budget demos are git-ignored):
    a run key needs only their count, which the record states."""

    def __init__(self, n: int) -> None:
        self.n = n

    def __len__(self) -> int:
        return self.n


def _budget(record: RunRecord):
    """The record's budget and protocol, with the method config it ran (a run may have set fields with --set)."""
    overrides = {"protocol": record.protocol}
    method_cfg = record.config.get("method")
    if isinstance(method_cfg, dict) and record.method not in ("expert", "random"):
        swept = record.sweep_point[0]  # the sweep sets that one itself
        overrides["methods"] = {record.method: {k: v for k, v in method_cfg.items() if k != swept}}
    if absorbing := record.config.get("absorbing_in_rl"):  # keyed only where it is not the env's own
        overrides["envs"] = {record.env: {"absorbing_in_rl": absorbing}}
    return load_budget(record.budget, overrides)


def _inputs(record: RunRecord) -> Inputs:
    budget = _budget(record).for_env(record.env)
    spec = env_spec(record.env, budget)
    expert = expert_key(spec, budget).name
    return Inputs(spec, budget, None, expert, _Transitions(record.demos.transitions), record.demos.source,
                  demos_n=record.config.get("demos_n"))


def _all():
    got = collect(RESULTS)
    return got, [*got.records, *got.reward_only]


def test_every_committed_record_loads():
    got, records = _all()
    assert not got.problems, got.problems
    assert len(records) + len(got.other_settings) > 100  # a budget change moves records, never loses them
    # the project's own runs come from its checkout: each names the commit of its code
    assert not [r.dir for r in [*records, *(r for r, _ in got.other_settings)] if r.git_commit is None]


def test_every_committed_record_recomputes_to_its_own_run_key():
    got, records = _all()
    records = [*records, *got.on_saved_reward, *got.fewer_demos]
    drifted = []
    for r in records:
        inputs = _inputs(r)
        if r.method in ("expert", "random"):
            out = reference_dir(r.method, r.env, r.seed, inputs, RESULTS)[1]
        elif r.on_saved_reward:  # RL on another run's reward: keyed by that run and the RL settings
            source = RunRecord.load(RESULTS / r.reward_from)
            out = saved_reward_dir(source, r.config["rl_timesteps"], inputs, RESULTS)[1]
        else:
            sweep = r.sweep.model_dump() if r.sweep else None
            out = plan_job(Job(r.method, r.env, r.seed), inputs, RESULTS, sweep, r.stages).out
        if out != r.dir:
            drifted.append(f"{r.dir.relative_to(RESULTS)} now keys to {out.name}")
    assert not drifted, "\n".join(drifted)


@pytest.mark.parametrize("field", ["expert", "demos"])
def test_records_name_the_expert_and_demonstrations_they_used(field):
    _, records = _all()
    for r in records:
        assert getattr(r, field), (r.dir, field)


def test_no_checkpoint_of_unfinished_work_is_committed():
    """Checkpoints (a run's `work/`, an expert's `checkpoint/`) stay visible to git so that they travel with an
    uncommitted checkout, but a commit of them is a mistake: they are deleted when the work finishes."""
    import shutil
    import subprocess

    if shutil.which("git") is None or not (RESULTS.parent / ".git").exists():
        pytest.skip("not a git checkout")
    tracked = subprocess.run(["git", "ls-files", "results"], cwd=RESULTS.parent, capture_output=True, text=True,
                             check=True).stdout.splitlines()
    assert [p for p in tracked if "/work/" in p or "/checkpoint/" in p] == []


def test_the_committed_report_says_each_thing_once_and_shows_exactly_the_committed_figures():
    """REPORT.md at the repository's root: no paragraph of over 200 characters twice, no prose line over 400, and
    its figure links are the PNGs under results/figures/, each of which exists."""
    import re
    from collections import Counter

    from fakes import unwrapped

    text = (RESULTS.parent / "REPORT.md").read_text()
    paragraphs = [p for p in unwrapped(text).split("\n\n") if not p.startswith(("|", "#", "!["))]
    assert not [p[:80] for p, n in Counter(p for p in paragraphs if len(p) > 200).items() if n > 1]
    assert not [line for line in text.splitlines() if len(line) > 400 and not line.startswith("|")]
    linked = set(re.findall(r"\]\(results/figures/([^)]+\.png)\)", text))
    assert linked == {p.name for p in (RESULTS / "figures").glob("*.png")}


def _make_default(makefile: str, name: str) -> str:
    return re.search(rf"^{name}\s*\?=\s*(\S+)", makefile, flags=re.M).group(1)


def test_make_bench_over_the_committed_results_has_no_job_to_run():
    """`make bench` on a fresh clone reruns nothing: its own `bench run` command, with the Makefile's defaults, finds
    every job finished in the committed results (its dry run lists none to run or partial)."""
    from typer.testing import CliRunner

    from bench.cli import app

    makefile = (RESULTS.parent / "Makefile").read_text()
    recipe = re.search(r"^bench:.*\n\t\$\(BIN\)/bench (run [^\n]+)", makefile, flags=re.M).group(1)
    args = re.sub(r"\$\((\w+)\)", lambda m: _make_default(makefile, m.group(1)), recipe).split()
    res = CliRunner().invoke(app, [*args, "--results", str(RESULTS), "--dry-run"], env={"COLUMNS": "250"})
    assert res.exit_code == 0, res.output
    assert re.search(r"^\d+ finished$", res.output, flags=re.M), res.output[-600:]  # not "…, N to run"


def test_the_committed_report_opens_with_the_verdict_and_a_ranking_of_every_method():
    """REPORT.md's first 40 lines: the best method, whether the paper's method reproduces, and the ranking table with
    a row for every method of the headline part's Table 1; no Findings bullet wraps past 3 lines."""
    from test_report_findings import _bullets

    text = (RESULTS.parent / "REPORT.md").read_text()
    opening = "\n".join(text.splitlines()[:40])
    assert "- Best under budget `quick`, protocol `fixed`, by IQM" in opening and " reproduce?** **" in opening
    ranked = {line.split("|")[1].strip().split(" (")[0] for line in opening.split("### Ranking")[1].splitlines()
              if line.startswith("| ") and not line.startswith("| method")}
    table1 = text.split("## Budget `quick`, protocol `fixed`")[1].split("### Table 1")[1].split("\n\n")[1]
    methods = {line.split("|")[1].strip().split(" (")[0] for line in table1.splitlines()[2:]} - {"expert", "random"}
    assert ranked == methods
    findings = text.split("## Findings")[1].split("## How to read")[0]
    assert not [b for b in _bullets(findings) if len(b) > 3]


def test_every_committed_reward_loads_as_data():
    """Every reward committed with its record is in the data format (`methods.saving`): it loads without
    unpickling and scores states."""
    import numpy as np

    from bench.core.envs import get_spec
    from methods.base import load_reward

    paths = sorted(RESULTS.glob("runs/*/*/*/*/reward-fp16.pt"))
    assert paths
    for path in paths:
        reward = load_reward(path)
        spec = get_spec(RunRecord.load(path.parent).env)
        obs = np.zeros((2, spec.obs_dim), dtype=np.float32)
        acts = np.stack([spec.spaces[1].sample() for _ in range(2)])
        assert np.isfinite(reward.reward(obs, acts, obs)).all(), path
