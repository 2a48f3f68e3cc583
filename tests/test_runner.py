"""The grid runner: kill -9 and rerun, concurrent runners, and the process and Ray executors agree."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bench.core.config import load_budget
from bench.core.store import REWARD_FILE
from bench.run.inputs import held_out_expert, prepare
from bench.run.runner import expand
from methods.base import load_reward

GRID = ["run", "--methods", "bc,constant,solo-irl", "--envs", "CartPole-v1", "--budget", "smoke"]


def _bench(args, results: Path, **popen) -> subprocess.Popen:
    env = {**os.environ, "CI": "true", "BENCH_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-m", "bench.cli", *args, "--results", str(results)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)


def _wait(proc: subprocess.Popen, timeout: int = 600) -> None:
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err


def _records(results: Path) -> dict[tuple, dict]:
    out = {}
    for p in (results / "runs").glob("*/*/*/*/record.json"):
        rec = json.loads(p.read_text())
        key = (rec["method"], rec["env"], rec["seed"])
        assert key not in out, f"two finished runs for {key}"
        out[key] = {"returns": rec["eval"]["returns"], "mtime": p.stat().st_mtime_ns, "path": p}
    return out


def test_expand_orders_reference_rows_first():
    jobs = expand(["bc"], ["CartPole-v1"], [0, 1])
    assert [(j.method, j.seed) for j in jobs] == [("expert", 0), ("random", 0), ("bc", 0), ("expert", 1),
                                                   ("random", 1), ("bc", 1)]


@pytest.mark.slow
def test_kill_and_rerun_equals_an_uninterrupted_run(tmp_path):
    clean, killed = tmp_path / "clean", tmp_path / "killed"
    _wait(_bench([*GRID, "--seeds", "0,1"], clean))
    proc = _bench([*GRID, "--seeds", "0,1"], killed, start_new_session=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        finished = [k for k in _records(killed) if k[0] not in ("expert", "random")]
        if finished:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the grid ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate()
    before = _records(killed)
    assert 0 < len(before) < len(_records(clean))
    _wait(_bench([*GRID, "--seeds", "0,1"], killed))
    after, reference = _records(killed), _records(clean)
    assert after.keys() == reference.keys()
    for key, rec in before.items():
        assert after[key]["mtime"] == rec["mtime"], f"{key} was redone"
    for key, rec in reference.items():
        assert after[key]["returns"] == rec["returns"], key
    # Checkpoints are left visible (untracked) only while work is unfinished: finished runs hold none.
    assert not list((killed / "runs").glob("*/*/*/*/work")), "a finished run kept its checkpoints"
    # A learned reward is diagnosed with the discount its RL uses (CartPole: PPO, Table 3's γ = 0.99).
    solo = json.loads(reference[("solo-irl", "CartPole-v1", 0)]["path"].read_text())["diagnostics"]
    assert solo["gamma"] == 0.99 and np.isfinite([solo["discounted_return_expert"], solo["discounted_return_random"],
                                                  solo["discounted_return_policy"]]).all()
    # The learned reward outlives the checkpoints, and the kept file is the reward the record diagnosed.
    run = reference[("solo-irl", "CartPole-v1", 0)]["path"].parent
    inputs = prepare("CartPole-v1", load_budget("smoke"), clean)
    held_out = held_out_expert(inputs, clean)
    kept = load_reward(run / REWARD_FILE)
    assert np.isclose(kept.reward(held_out.obs, held_out.acts, held_out.next_obs).mean(), solo["mean_reward_expert"],
                      rtol=1e-5, atol=1e-7)  # another thread count: fp32 sums may reorder
    for key, rec in reference.items():
        assert (rec["path"].parent / REWARD_FILE).exists() == (key[0] == "solo-irl"), key
    # Curves are one compact line (a paper-budget run's indented curves passed 8 MB); the record stays readable.
    curves = run / "curves.json"
    assert len(curves.read_text().splitlines()) == 1 and json.loads(curves.read_text())["rl_true_return"]
    assert len((run / "record.json").read_text().splitlines()) > 1


@pytest.mark.slow
def test_two_runners_on_one_results_dir(tmp_path):
    procs = [_bench([*GRID, "--seeds", "0,1"], tmp_path) for _ in range(2)]
    for p in procs:
        _wait(p)
    records = _records(tmp_path)  # asserts one finished run per key
    assert len(records) == 5 * 2
    dirs = list((tmp_path / "runs").glob("*/*/*/*"))
    assert len(dirs) == len(records)  # no second, half-written directory for any run


@pytest.mark.slow
def test_ray_executor_matches_process_executor(tmp_path):
    pytest.importorskip("ray")
    grid = ["run", "--methods", "bc,constant", "--envs", "CartPole-v1", "--budget", "smoke", "--seeds", "0,1",
            "--workers", "2"]
    _wait(_bench([*grid, "--executor", "process"], tmp_path / "process"))
    _wait(_bench([*grid, "--executor", "ray"], tmp_path / "ray"))
    a, b = _records(tmp_path / "process"), _records(tmp_path / "ray")
    assert a.keys() == b.keys() and len(a) == 8
    for key in a:
        assert a[key]["returns"] == b[key]["returns"], key


def test_a_run_records_every_attempt_its_commit_and_dirty_flag(tmp_path):
    """A killed run's attempts survive in its work/ beside the checkpoints; the record keeps them all."""
    from bench.core.store import git_commit, git_dirty
    from bench.run.inputs import Job
    from bench.run.pipeline import ATTEMPTS, run_job

    budget = load_budget("smoke")
    inputs = prepare("CartPole-v1", budget, tmp_path)
    first = run_job(Job("constant", "CartPole-v1", 0), inputs, tmp_path)
    assert len(first.attempts) == 1 and first.git_commit == git_commit()
    assert first.git_dirty == git_dirty() and first.finished_at >= first.attempts[0].started_at
    # The same job again, as a rerun after a kill: an earlier attempt (another commit) waits in work/.
    run = next((tmp_path / "runs" / "constant").glob("*/*/*"))
    (run / "record.json").unlink()
    earlier = {"git_commit": "0" * 40, "git_dirty": True, "started_at": "2026-01-01T00:00:00+00:00"}
    (run / "work").mkdir()
    (run / "work" / ATTEMPTS).write_text(json.dumps([earlier]))
    again = run_job(Job("constant", "CartPole-v1", 0), inputs, tmp_path)
    assert again.attempts[0].model_dump(exclude_none=True) == earlier and len(again.attempts) == 2
    assert again.git_dirty is True  # any dirty attempt marks the run
    assert again.git_commit == git_commit()  # the attempt that finished it


def test_a_run_outside_a_git_checkout_finishes_and_says_its_commit_is_unknown(tmp_path, monkeypatch):
    """An installed copy (no git tree) has no commit and no dirty flag: the run still finishes and writes its record
    (it failed validation after all its compute before), the commit None and the dirty flag unknown, unless an
    earlier attempt was dirty."""
    from bench.core import store
    from bench.run.inputs import Job
    from bench.run.pipeline import ATTEMPTS, run_job
    from bench.run.record import RunRecord

    monkeypatch.setattr(store, "_code_provenance", lambda: (None, None))
    inputs = prepare("CartPole-v1", load_budget("smoke"), tmp_path)
    record = run_job(Job("constant", "CartPole-v1", 0), inputs, tmp_path)
    assert record.git_commit is None and record.git_dirty is None and record.attempts[0].git_commit is None
    assert RunRecord.load(record.dir).git_commit is None  # written and read back
    (record.dir / "record.json").unlink()
    (record.dir / "work").mkdir()
    (record.dir / "work" / ATTEMPTS).write_text(json.dumps([{"git_commit": "0" * 40, "git_dirty": True,
                                                             "started_at": "2026-01-01T00:00:00+00:00"}]))
    assert run_job(Job("constant", "CartPole-v1", 0), inputs, tmp_path).git_dirty is True


def test_the_dirty_flag_counts_the_code_not_results(tmp_path):
    """A regenerated figure or a finished run under results/ changes no code; an edit to a tracked source does."""
    import subprocess

    from bench.core.store import git_dirty

    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    (tmp_path / "bench").mkdir()
    (tmp_path / "results" / "figures").mkdir(parents=True)
    (tmp_path / "bench" / "code.py").write_text("x = 1\n")
    (tmp_path / "results" / "figures" / "a.png").write_bytes(b"one")
    git("init", "-q")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "init")
    assert git_dirty(tmp_path / "bench") is False
    (tmp_path / "results" / "figures" / "a.png").write_bytes(b"two")
    assert git_dirty(tmp_path / "bench") is False
    (tmp_path / "bench" / "code.py").write_text("x = 2\n")
    assert git_dirty(tmp_path / "bench") is True
    assert git_dirty(tmp_path.parent / "not-a-checkout-at-all") is None


def test_a_score_that_is_not_a_number_never_reaches_a_record(tmp_path):
    """Data scaled so far that BC's actions come out NaN once wrote `"mean": NaN` (not JSON); now no record."""
    from fakes import record

    from bench.core.errors import BenchError

    bad = record("bc", mean=float("nan"))
    with pytest.raises(BenchError, match="not all finite"):
        bad.write(tmp_path)
    assert not (tmp_path / "record.json").exists()
    record("bc", mean=1.0).write(tmp_path)
    assert (tmp_path / "record.json").exists()


def test_a_record_that_does_not_read_is_one_line_and_is_kept(tmp_path):
    """A truncated record.json (half of it) was a JSONDecodeError traceback; it may be a finished run's only copy,
    so it is named and left in place, never overwritten."""
    from bench.core.errors import BenchError
    from bench.run.pipeline import once

    out = tmp_path / "run"
    out.mkdir()
    (out / "record.json").write_text('{"method": "bc", "env": "Cart')
    with pytest.raises(BenchError, match="record.json is not a readable run record"):
        once(out, lambda: pytest.fail("a broken record must not start the run again"))
    assert (out / "record.json").read_text() == '{"method": "bc", "env": "Cart'


def test_the_env_s_own_data_is_never_rejected_for_leaving_its_declared_bounds(cartpole_demos):
    """LunarLander-v3's own rollout leaves its declared ±2.5 and was rejected; the bounds check is for user files."""
    import dataclasses

    from bench.core.demos import validate
    from bench.core.envs import get_spec
    from bench.core.errors import BenchError

    obs = cartpole_demos.obs.copy()
    obs[0, 2] = 0.5  # θ past CartPole's declared ±0.418
    outside = dataclasses.replace(cartpole_demos, obs=obs)
    validate(outside, get_spec("CartPole-v1"), "rollout", user_supplied=False)
    with pytest.raises(BenchError, match="outside CartPole-v1's observation bounds"):
        validate(outside, get_spec("CartPole-v1"), "a user's file")


def test_a_resumed_run_says_it_resumes(tmp_path, caplog):
    """A killed run that resumed said nothing about it; its second attempt now names itself and the first."""
    import logging

    from bench.run.pipeline import _start_attempt

    with caplog.at_level(logging.WARNING, logger="bench.run.pipeline"):
        _start_attempt(tmp_path, "paper")
        assert "resuming" not in caplog.text
        attempts = _start_attempt(tmp_path, "paper")
    assert len(attempts) == 2 and f"resuming (attempt 2; the first started {attempts[0]['started_at']})" in caplog.text


FALL_AT = 5
"""Where `_falling` makes each noisy rung's episodes fall."""


def _falling(rungs: list) -> list:
    """The ladder with every episode of its noisy rungs (all but the expert's) falling at step `FALL_AT`: from there
    on its state stays the one it reached, as `fixed`'s absorbing wrapper repeats a terminal observation. CartPole's
    own ladder never absorbs, so without this the falls-only backfill below would be checked on zeros."""
    fell = [rungs[0]]
    for rung in rungs[1:]:
        obs, next_obs = rung.obs.copy(), rung.next_obs.copy()
        for ep in rung.episodes():
            start = ep.start + FALL_AT
            obs[start:ep.stop] = next_obs[start:ep.stop] = rung.obs[start]
        fell.append(dataclasses.replace(rung, obs=obs, next_obs=next_obs))
    return fell


def test_a_backfilled_ladder_equals_the_one_the_run_computed(tmp_path, monkeypatch):
    """A smoke run diagnoses its reward on the policy ladder (here one whose noisy rungs fall: `_falling`); with
    those fields taken out of its record, `bench backfill` puts back the same numbers from the stored reward, names
    where they came from, changes nothing else, and leaves a run without a stored reward as it is."""
    import json

    from typer.testing import CliRunner

    from bench.cli import app
    from bench.core.config import load_budget
    from bench.run import inputs, pipeline, saved_rewards
    from bench.run.record import RunRecord
    from bench.run.runner import Grid, run_grid
    from bench.run.saved_rewards import backfill_ladder

    ladder_of = inputs.policy_ladder
    for module in (pipeline, saved_rewards):  # the run's diagnosis, and the backfill's
        monkeypatch.setattr(module, "policy_ladder", lambda inputs, results: _falling(ladder_of(inputs, results)))
    run = next(r for r in run_grid(Grid(["logreg-irl"], ["CartPole-v1"], [0], load_budget("smoke"), tmp_path))
               if r.method == "logreg-irl")
    path = run.dir / "record.json"
    original = json.loads(path.read_text())
    ladder = {k: v for k, v in original["diagnostics"].items() if (k.startswith("ladder_") and k != "ladder_from") or k.startswith("epic_")}
    assert len(ladder["ladder_true_return"]) == 6
    rungs = _falling(ladder_of(inputs.peek("CartPole-v1", load_budget("smoke"), tmp_path), tmp_path))
    assert ladder["ladder_falls"] == sum(r.n_episodes for r in rungs[1:]) > 0
    assert ladder["ladder_fall_reward"] is not None and ladder["ladder_expert_live_reward"] is not None
    stripped = {**original, "diagnostics": {k: v for k, v in original["diagnostics"].items() if k not in ladder}}
    path.write_text(json.dumps(stripped))
    done = backfill_ladder(tmp_path)
    assert done.added == [run.dir] and not done.no_reward
    back = json.loads(path.read_text())
    for k, v in ladder.items():
        assert back["diagnostics"][k] == (pytest.approx(v) if v is not None else None), k
    assert back["diagnostics"]["ladder_from"] == "reward.pt"
    assert {k: v for k, v in back.items() if k != "diagnostics"} == {k: v for k, v in original.items()
                                                                      if k != "diagnostics"}
    assert backfill_ladder(tmp_path).added == []  # done once
    # a record made before the ladder's falls were logged gains them alone: its τ (set apart here) is kept
    falls = ("ladder_falls", "ladder_fall_reward", "ladder_expert_live_reward")
    before_falls = {**original, "diagnostics": {**{k: v for k, v in original["diagnostics"].items() if k not in falls},
                                                "ladder_tau": 0.123}}
    path.write_text(json.dumps(before_falls))
    assert backfill_ladder(tmp_path).added == [run.dir]
    back = json.loads(path.read_text())["diagnostics"]
    assert back["ladder_tau"] == 0.123
    for k in falls:
        assert back[k] == pytest.approx(ladder[k]), k
    assert back.get("ladder_from") is None  # the run computed its τ and EPIC itself
    path.write_text(json.dumps(stripped))
    (run.dir / "reward.pt").unlink()
    res = CliRunner().invoke(app, ["backfill", "--results", str(tmp_path)])
    assert res.exit_code == 0 and "added to 0 runs; 1 lack a stored reward" in res.stdout
    assert RunRecord.load(run.dir).diagnostics.ladder_tau is None
    # not learned again: a run of another env, method or budget than asked for, or one at other settings than
    # today's (here a method field the budget no longer gives), which no reward-quality table shows
    for other in (["--envs", "Hopper-v5"], ["--methods", "red"], ["--budgets", "quick,paper"]):
        res = CliRunner().invoke(app, ["backfill", "--relearn", *other, "--results", str(tmp_path)])
        assert res.exit_code == 0 and "rewards learned again: 0; not: 0" in res.stdout, (other, res.stdout)
    elsewhere = {**stripped, "config": {**stripped["config"], "method": {**stripped["config"]["method"],
                                                                         "weight_decay": 0.5}}}
    path.write_text(json.dumps(elsewhere))
    res = CliRunner().invoke(app, ["backfill", "--relearn", "--results", str(tmp_path)])
    assert res.exit_code == 0 and "rewards learned again: 0; not: 0" in res.stdout, res.stdout
    # learned on another kind of machine: not tried (its AUCs would not be reproduced), named with the reason
    moved = {**stripped, "attempts": [{**a, "cpu": "another kind of CPU"} for a in stripped["attempts"]]}
    path.write_text(json.dumps(moved))
    res = CliRunner().invoke(app, ["backfill", "--relearn", "--results", str(tmp_path)])
    assert res.exit_code == 0 and "rewards learned again: 0; not: 1" in res.stdout, res.stdout
    assert "learned on another kind of CPU, this is" in " ".join(res.stdout.split()) and not (run.dir / "work").exists()
    # learned again (the same reward: its AUCs are checked against the record's), then backfilled; a run resumed
    # here and finished on another kind of machine is still tried (a rule reading the finishing attempt's CPU is not)
    path.write_text(json.dumps({**stripped, "attempts": [*stripped["attempts"], moved["attempts"][0]]}))
    res = CliRunner().invoke(app, ["backfill", "--relearn", "--envs", "CartPole-v1", "--results", str(tmp_path)])
    assert res.exit_code == 0 and "rewards learned again: 1; not: 0" in res.stdout, res.stdout
    assert (run.dir / "reward.pt").exists() and not (run.dir / "work").exists()
    again = RunRecord.load(run.dir).diagnostics
    assert again.ladder_tau == (pytest.approx(ladder["ladder_tau"]) if ladder["ladder_tau"] is not None else None)
    assert again.epic_true_reward_exact is not None
