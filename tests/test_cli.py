"""The CLI: every bad input is one line on stderr, exit code 2, and leaves what was written untouched."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from bench.cli import app

runner = CliRunner()


def _snapshot(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in root.rglob("*") if p.is_file()
    }


@pytest.fixture
def results(tmp_path):
    """A results dir that already holds a finished record, which no failing command may touch."""
    root = tmp_path / "results"
    rec = root / "runs" / "bc" / "CartPole-v1" / "smoke" / "seed0-abc" / "record.json"
    rec.parent.mkdir(parents=True)
    rec.write_text(json.dumps({"eval": {"mean": 1.0}}))
    return root


def _bad_demos(tmp_path, cartpole_demos, kind):
    path = tmp_path / f"{kind}.npz"
    arrays = {k: getattr(cartpole_demos, k) for k in ("obs", "next_obs", "acts", "rewards", "terminated",
                                                       "truncated", "episode_lengths")}
    if kind == "shape":
        arrays["obs"] = np.zeros((len(cartpole_demos), 7), dtype=np.float32)
    elif kind == "nan":
        arrays["next_obs"] = arrays["next_obs"].copy()
        arrays["next_obs"][3, 1] = np.nan
    elif kind == "empty-episode":
        arrays["episode_lengths"] = np.array([0, *arrays["episode_lengths"]])
    elif kind == "negative-length":
        n = int(arrays["episode_lengths"].sum())
        arrays["episode_lengths"] = np.array([-5, n + 5])
    elif kind == "complex":
        arrays["obs"] = arrays["obs"].astype(np.complex64)
    elif kind == "out-of-bounds":
        arrays["obs"] = arrays["obs"].copy()
        arrays["obs"][0, 2] = 1e30  # θ: CartPole-v1's observation space bounds it to ±0.418
    elif kind == "pickle":
        arrays["acts"] = np.array([None] * len(cartpole_demos), dtype=object)
    elif kind == "npy":
        np.save(path.with_suffix(".npy"), arrays["obs"])
        path.with_suffix(".npy").rename(path)  # a user's obs.npy under any name
        return path
    elif kind == "text":
        path.write_text("obs,next_obs\n0.1,0.2\n")
        return path
    elif kind == "scalar-rewards":
        arrays["rewards"] = np.float64(1.0)
    elif kind == "half-terminated":
        arrays["terminated"] = np.full(len(cartpole_demos), 0.5)
    elif kind == "terminated-2d":
        arrays["terminated"] = np.stack([arrays["terminated"]] * 2, axis=1)
    elif kind == "rewards-2d":
        arrays["rewards"] = np.stack([arrays["rewards"]] * 2, axis=1)
    elif kind == "starts-disagree":
        starts = np.zeros(len(cartpole_demos), dtype=bool)
        starts[0] = True  # one episode, where episode_lengths says several
        arrays["episode_starts"] = starts
    elif kind == "half-starts":
        arrays.pop("episode_lengths")
        arrays["episode_starts"] = np.full(len(cartpole_demos), 0.5)
    elif kind == "scaled":
        arrays["obs"], arrays["next_obs"] = arrays["obs"] * 1e29, arrays["next_obs"] * 1e29
        for k in ("obs", "next_obs"):  # only the unbounded velocities: x and θ stay inside CartPole's bounds
            arrays[k][:, [0, 2]] = getattr(cartpole_demos, k)[:, [0, 2]]
    elif kind == "huge-header":
        import io
        import zipfile

        with zipfile.ZipFile(path, "w") as archive:
            for k, v in arrays.items():
                buf = io.BytesIO()
                if k == "obs":  # a header claiming 2.5e9 rows over a few bytes: 37 GiB if believed
                    np.lib.format.write_array_header_1_0(buf, {"descr": "<f4", "fortran_order": False,
                                                              "shape": (2_500_000_000, 4)})
                    buf.write(b"\0" * 64)
                else:
                    np.lib.format.write_array(buf, np.asarray(v))
                archive.writestr(f"{k}.npy", buf.getvalue())
        return path
    elif kind == "one-state":
        arrays["obs"] = np.zeros_like(arrays["obs"]) + 0.01
        arrays["next_obs"] = arrays["obs"].copy()
    elif kind == "fifo":
        os.mkfifo(path)
        return path
    with open(path, "wb") as fh:
        np.savez(fh, allow_pickle=True, **arrays)
    if kind == "truncated":
        path.write_bytes(path.read_bytes()[:1000])
    return path


BAD = {
    "unknown env": (["run", "--envs", "NoSuchEnv-v0"], "unknown env 'NoSuchEnv-v0'"),
    "unknown method": (["run", "--methods", "bc,nosuch"], "unknown method 'nosuch'"),
    "unknown budget": (["run", "--budget", "huge"], "unknown budget 'huge'"),
    "bad seeds": (["run", "--seeds", "0,x"], "--seeds"),
    "unknown field": (["run", "--set", "eval_episodez=3"], "unknown field"),
    "expert missing": (["experts", "eval", "CartPole-v1"], "no expert at"),
    "seed twice": (["run", "--seeds", "0,0"], "lists a seed twice"),
    "negative steps": (["run", "--methods", "constant", "--set", "rl_timesteps=-5"],
                       "rl_timesteps must be a positive integer"),
    "zero episodes": (["run", "--set", "eval_episodes=0"], "eval_episodes must be a positive integer or left out"),
    "a string for steps": (["run", "--set", "rl_timesteps=many"], "field 'rl_timesteps' expects"),
    "unknown protocol": (["run", "--protocol", "endless"], "protocol"),
    "unknown RL setup": (["run", "--set", "envs.Hopper-v5.rl_algo=sac-magic"], "unknown RL setup 'sac-magic'"),
    "report budget": (["report", "--budgets", "huge"], "unknown budget(s) huge"),
    "backfill budget": (["backfill", "--relearn", "--budgets", "quick,huge"], "unknown budget(s) huge"),
    "noise σ below 0": (["run", "--set", "methods.solo-irl.noise_std=-0.5"], "noise_std must be ≥ 0"),
    "rl-length of no run": (["rl-length", "no/such/run", "--timesteps", "1000"], "is not a finished run"),
    "rl-length steps": (["rl-length", "no/such/run", "--timesteps", "-5"], "positive step counts"),
    "seed past numpy's": (["run", "--seeds", "4294967296"], "--seeds expects integers from 0 to"),
    "a method twice": (["run", "--methods", "bc,bc"], "--methods names bc twice"),
    "an env twice": (["run", "--envs", "Hopper-v5,Hopper-v5"], "--envs names Hopper-v5 twice"),
    "threads below 0": (["--threads", "-4", "run"], "--threads (BENCH_THREADS) must be ≥ 0"),
    "config a directory": (["run", "--config", "."], "is a directory: name a .toml file"),
    "learning rate below 0": (["run", "--set", "methods.bc.lr=-1"], "field 'lr' must be > 0, got -1.0"),
    "epochs below 0": (["run", "--set", "methods.bc.epochs=-3"], "field 'epochs' must be ≥ 0"),
    "empty batch": (["run", "--set", "methods.bc.batch_size=0"], "field 'batch_size' must be > 0"),
    "a method nobody has": (["run", "--set", "methods.nosuch.lr=1"], "unknown method 'nosuch'"),
    "an env nobody has": (["run", "--set", "envs.NoSuchEnv-v0.rl_timesteps=5"], "unknown env 'NoSuchEnv-v0'"),
    "a PPO keyword PPO lacks": (["run", "--set", "rl_hyperparams.PPO.not_a_kwarg=3"],
                                "PPO takes no parameter 'not_a_kwarg'"),
    "a learning rate that is a word": (["run", "--set", "rl_hyperparams.PPO.learning_rate=abc"],
                                       "PPO's 'learning_rate' must be a number"),
    "an empty seed": (["run", "--seeds", "0,,1"], "--seeds has an empty item in '0,,1'"),
    "an empty method": (["run", "--methods", "bc,,red"], "--methods has an empty item in 'bc,,red'"),
    "an empty env": (["run", "--envs", "CartPole-v1,"], "--envs has an empty item"),
    "an empty budget": (["report", "--budgets", "quick,,paper"], "--budgets has an empty item"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_arguments(results, case):
    args, message = BAD[case]
    before = _snapshot(results)
    res = runner.invoke(app, [*args, "--results", str(results)])
    assert res.exit_code == 2, res.output
    assert message in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert _snapshot(results) == before


def test_config_that_does_not_parse(tmp_path, results):
    bad = tmp_path / "bad.toml"
    bad.write_text("eval_episodes = = 3\n")
    before = _snapshot(results)
    res = runner.invoke(app, ["run", "--config", str(bad), "--results", str(results)])
    assert res.exit_code == 2 and "does not parse as TOML" in res.stderr
    assert _snapshot(results) == before


def test_results_directory_that_cannot_be_created(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    for args in (["run", "--methods", "bc", "--envs", "CartPole-v1", "--budget", "smoke"],
                 ["demos", "CartPole-v1", "--budget", "smoke"], ["experts", "train", "CartPole-v1", "--budget", "smoke"]):
        res = runner.invoke(app, [*args, "--results", str(blocker / "results")])
        assert res.exit_code == 2, res.output
        assert "cannot be written" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert blocker.read_text() == "not a directory"


def test_results_directory_probe_is_the_runs_own(results, monkeypatch):
    """Two runs started together on one results directory: each probes with a file of its own. Seen: a shared
    probe name let one run unlink the other's between its touch and unlink, and the second stopped with "cannot be
    written: No such file or directory". Here a second run's whole probe happens inside the first's, just before
    the first unlinks; and a foreign probe (a directory) sits at the old shared name."""
    import os

    from bench import cli

    real_unlink, interleaved = os.unlink, []

    def unlink_after_another_run(path, *args, **kwargs):
        if not interleaved:
            interleaved.append(path)
            assert cli._writable(results) == results  # the other run, probing in between
        return real_unlink(path, *args, **kwargs)

    monkeypatch.setattr(os, "unlink", unlink_after_another_run)
    assert cli._writable(results) == results and interleaved
    monkeypatch.setattr(os, "unlink", real_unlink)
    (results / ".write-check").mkdir()
    assert cli._writable(results) == results
    assert sorted(p.name for p in results.iterdir() if p.name.startswith(".write-check")) == [".write-check"]


@pytest.mark.parametrize("kind, message", [
    ("shape", "obs has shape"), ("nan", "NaN or inf"), ("empty-episode", "has length 0"),
    ("negative-length", "episode 0 has length -5"), ("complex", "'obs' is not real-valued"),
    ("out-of-bounds", "obs dimension 2 is 1e+30 at transition 0, outside CartPole-v1's observation bounds"),
    ("pickle", "pickle"), ("truncated", "truncated or corrupt"),
    ("npy", "not a .npz file (a single .npy array)"), ("text", "not a .npz file (not a zip archive)"),
    ("scalar-rewards", "array 'rewards' is a single value"), ("half-terminated", "'terminated' must be boolean"),
    ("terminated-2d", "array 'terminated' has shape"), ("rewards-2d", "rewards have shape"),
    ("starts-disagree", "episode_lengths and episode_starts both given and they disagree"),
    ("half-starts", "episode_starts must be boolean"), ("scaled", "array 'obs' has values beyond ±1e+15"),
    ("huge-header", "array 'obs' claims shape (2500000000, 4)"), ("fifo", "not a regular file"),
    ("one-state", "every state is the same"),
])
def test_malformed_demonstrations(tmp_path, results, cartpole_demos, kind, message):
    path = _bad_demos(tmp_path, cartpole_demos, kind)
    before = _snapshot(results)
    res = runner.invoke(app, ["run", "--methods", "bc", "--envs", "CartPole-v1", "--budget", "smoke",
                              "--demos", str(path), "--results", str(results)])
    assert res.exit_code == 2, res.output
    assert message in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert _snapshot(results) == before  # failed before training any expert
    check = runner.invoke(app, ["demos", "CartPole-v1", "--check", str(path), "--results", str(results)])
    assert check.exit_code == 2 and message in check.stderr and len(check.stderr.strip().splitlines()) == 1


def test_flags_as_numbers_0_and_1_are_accepted_and_a_file_past_the_size_cap_is_not(tmp_path, results, cartpole_demos,
                                                                                   monkeypatch):
    from bench.core import demos

    path = tmp_path / "float-flags.npz"
    arrays = {k: getattr(cartpole_demos, k) for k in ("obs", "next_obs", "acts", "rewards", "episode_lengths")}
    np.savez(path, terminated=cartpole_demos.terminated.astype(np.float32),
             truncated=cartpole_demos.truncated.astype(np.int64), **arrays)
    check = runner.invoke(app, ["demos", "CartPole-v1", "--check", str(path), "--results", str(results)])
    assert check.exit_code == 0, check.output
    monkeypatch.setattr(demos, "MAX_FILE_BYTES", 1000)  # this file's arrays are ~30 kB uncompressed
    check = runner.invoke(app, ["demos", "CartPole-v1", "--check", str(path), "--results", str(results)])
    assert check.exit_code == 2 and "a demonstrations file may hold" in check.stderr


def test_a_user_file_overwritten_with_other_data_is_another_run(tmp_path, cartpole_demos):
    """The run key holds a hash of a user file's bytes, not only its path: the same path with other data is not
    the finished run it once was."""
    from bench.core.config import load_budget
    from bench.run.inputs import Job, prepare
    from bench.run.keys import plan_job

    path = tmp_path / "mine.npz"
    cartpole_demos.save(path)
    budget = load_budget("smoke")
    first = plan_job(Job("bc", "CartPole-v1", 0), prepare("CartPole-v1", budget, tmp_path / "r", path),
                    tmp_path / "r").out
    np.savez(path, **{k: getattr(cartpole_demos, k) for k in ("obs", "next_obs", "acts", "terminated",
                                                               "truncated", "episode_lengths")},
             rewards=cartpole_demos.rewards * 2)
    second = plan_job(Job("bc", "CartPole-v1", 0), prepare("CartPole-v1", budget, tmp_path / "r", path),
                     tmp_path / "r").out
    assert first != second


def test_check_accepts_a_plain_npy_name_only_as_an_error(tmp_path, results):
    obs = tmp_path / "obs.npy"
    np.save(obs, np.zeros((3, 4), dtype=np.float32))
    res = runner.invoke(app, ["demos", "CartPole-v1", "--check", str(obs), "--results", str(results)])
    assert res.exit_code == 2 and "a single .npy array" in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_list_shows_needs():
    res = runner.invoke(app, ["list"])
    assert res.exit_code == 0 and "bc" in res.stdout and "state-action" in res.stdout


def _bench(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "CI": "true", "BENCH_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "bench.cli", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=600)


@pytest.mark.slow
def test_smoke_run_end_to_end_and_deterministic(tmp_path):
    """Expert → demos → BC → evaluation → record, through a real subprocess; twice, with the same numbers."""
    records = []
    for name in ("a", "b"):
        res = _bench("run", "--methods", "bc", "--envs", "CartPole-v1", "--budget", "smoke", "--seeds", "0",
                     "--results", str(tmp_path / name), cwd=tmp_path)
        assert res.returncode == 0, res.stderr
        found = sorted((tmp_path / name / "runs").glob("*/CartPole-v1/smoke/*/record.json"))
        assert [p.parts[-5] for p in found] == ["bc", "expert", "random"]
        records.append({p.parts[-5]: json.loads(p.read_text()) for p in found})
    for row in ("bc", "expert", "random"):
        assert records[0][row]["eval"]["returns"] == records[1][row]["eval"]["returns"]
    bc = records[0]["bc"]
    assert bc["cost"]["reward_or_policy_learning"]["env_steps"] == 0
    assert bc["versions"]["stable-baselines3"] and bc["config"]["method"]["hidden"] == 64
    # A rerun finds every run finished and rewrites nothing.
    before = _snapshot(tmp_path / "a")
    res = _bench("run", "--methods", "bc", "--envs", "CartPole-v1", "--budget", "smoke", "--results",
                 str(tmp_path / "a"), cwd=tmp_path)
    assert res.returncode == 0 and _snapshot(tmp_path / "a") == before


@pytest.mark.parametrize("method", [pytest.param("solo-irl", marks=pytest.mark.slow), "logreg-irl"])
def test_perf_prints_every_variant_against_the_peak(method):
    out = runner.invoke(app, ["--threads", "1", "perf", "--method", method, "--hidden", "32", "--batch", "32",
                              "--steps", "3", "--peak-size", "128"])  # a small peak: bf16 is emulated on AVX2
    assert out.exit_code == 0, out.output
    for name in ("fp32", "bf16", "bf16+bits16", "bf16+bits16+fused", "÷ bf16 peak", "fp32 seed 1", f"{method} step"):
        assert name in out.output


def test_perf_refuses_a_peak_size_that_is_no_matrix():
    out = runner.invoke(app, ["perf", "--peak-size", "0"])
    assert out.exit_code == 2 and "--peak-size must be a positive matrix size" in out.stderr


def test_perf_refuses_a_method_it_does_not_measure():
    out = runner.invoke(app, ["perf", "--method", "bc"])
    assert out.exit_code != 0 and "perf measures" in out.output


def test_dry_run_says_which_jobs_are_finished_partial_or_to_run(tmp_path):
    results = tmp_path / "results"
    args = ["run", "--methods", "bc,constant", "--envs", "CartPole-v1", "--budget", "smoke", "--results", str(results)]
    fresh = runner.invoke(app, [*args, "--dry-run"])
    assert fresh.exit_code == 0 and "5 to run" in fresh.stdout and not results.exists()  # nothing written
    first = runner.invoke(app, ["run", "--methods", "bc", "--envs", "CartPole-v1", "--budget", "smoke",
                                "--results", str(results)])
    assert first.exit_code == 0 and "4 of 4 jobs to run; expected wall of the 4 jobs" in first.stdout  # said first
    again = runner.invoke(app, ["run", "--methods", "bc", "--envs", "CartPole-v1", "--budget", "smoke",
                                "--results", str(results)])
    assert "all 4 jobs finished: nothing to run" in again.stdout
    before = _snapshot(results)
    res = runner.invoke(app, [*args, "--dry-run"])
    assert res.exit_code == 0 and _snapshot(results) == before
    lines = {line.split("│")[1].strip(): line.split("│")[4].strip() for line in res.stdout.splitlines()
             if line.count("│") == 6 and "seed" in line}
    assert lines == {"expert CartPole-v1 seed 0": "finished", "random CartPole-v1 seed 0": "finished",
                     "bc CartPole-v1 seed 0": "finished", "constant CartPole-v1 seed 0": "to run"}
    # A killed run: its record gone, its checkpoints left in work/.
    bc_run = next((results / "runs" / "bc" / "CartPole-v1" / "smoke").iterdir())
    (bc_run / "record.json").unlink()
    (bc_run / "work").mkdir()
    res = runner.invoke(app, [*args, "--dry-run"])
    assert "1 partial" in res.stdout


def test_dry_run_expects_each_unfinished_job_to_take_the_median_wall_of_its_run_key_at_other_seeds(tmp_path):
    """bc seeds 0–2 finished (their walls set to 1 h, 2 h and 6 h), a run of another key at 100 h beside them: bc
    seed 3 expects 2 h (the median of its key's: their mean, 3 h, and any count of the other key's fail), constant
    nothing (none finished), a finished job nothing; the last line sums the expected hours and counts the jobs with
    nothing to go by. Then seed 0's run is said to have run on another kind of CPU: seed 3 expects the median of the
    two made on this kind, 4 h (all three's, 2 h, fails it)."""
    import json

    results = tmp_path / "results"
    assert runner.invoke(app, ["run", "--methods", "bc", "--envs", "CartPole-v1", "--budget", "smoke", "--seeds",
                               "0,1,2", "--results", str(results)]).exit_code == 0
    runs = results / "runs" / "bc" / "CartPole-v1" / "smoke"
    for run, hours in zip(sorted(runs.iterdir()), (1.0, 2.0, 6.0), strict=True):
        data = json.loads((run / "record.json").read_text())
        data["cost"] = {"reward_or_policy_learning": {"wall_s": hours * 3600 - 60, "env_steps": 0},
                        "eval": {"wall_s": 60.0}}
        (run / "record.json").write_text(json.dumps(data))
    other = runs / "seed5-anotherkey"
    other.mkdir()
    data["cost"] = {"reward_or_policy_learning": {"wall_s": 360_000.0, "env_steps": 0}}
    (other / "record.json").write_text(json.dumps(data))
    res = runner.invoke(app, ["run", "--methods", "bc,constant", "--envs", "CartPole-v1", "--budget", "smoke",
                              "--seeds", "0,1,2,3", "--results", str(results), "--dry-run"], terminal_width=250)
    assert res.exit_code == 0, res.output
    walls = {cells[1].strip(): cells[5].strip() for line in res.stdout.splitlines()
             if len(cells := line.split("│")) == 7 and "seed" in line}
    assert walls["bc CartPole-v1 seed 3"] == "2.00 h" and walls["bc CartPole-v1 seed 1"] == ""
    assert walls["constant CartPole-v1 seed 3"] == ""
    assert "expected wall of the " in res.stdout and ": 2.0 h run after run" in res.stdout
    assert "3 of 3 from runs on this kind of machine" in " ".join(res.stdout.split())

    def elsewhere(*seeds: int) -> str:
        """The dry-run of bc seed 3 after the runs of `seeds` are said to have run on another kind of CPU."""
        for seed in seeds:
            path = runs / sorted(p.name for p in runs.iterdir() if p.name.startswith(f"seed{seed}-"))[0]
            data = json.loads((path / "record.json").read_text())
            data["attempts"] = [{**a, "cpu": "Another CPU, DEFAULT"} for a in data["attempts"]]
            (path / "record.json").write_text(json.dumps(data))
        res = runner.invoke(app, ["run", "--methods", "bc", "--envs", "CartPole-v1", "--budget", "smoke", "--seeds",
                                  "3", "--results", str(results), "--dry-run"], terminal_width=250)
        return next(line for line in res.stdout.splitlines() if "bc CartPole-v1 seed 3" in line)

    assert "│ 4.00 h " in elsewhere(0)  # the median of the two made here
    assert "│ 2.00 h (other CPUs)" in elsewhere(1, 2)  # none made here: all three


def test_a_report_of_another_results_directory_never_overwrites_the_projects(tmp_path, monkeypatch):
    """`bench report --results elsewhere` writes elsewhere/REPORT.md; ./REPORT.md only for ./results or --out."""
    from fakes import write_record

    monkeypatch.chdir(tmp_path)
    (tmp_path / "REPORT.md").write_text("the project's report")
    other = tmp_path / "elsewhere"
    write_record(other / "runs" / "bc" / "CartPole-v1" / "quick" / "seed0-a", "bc", mean=10.0, protocol="paper")
    res = runner.invoke(app, ["report", "--results", str(other)])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "REPORT.md").read_text() == "the project's report"
    assert "| bc | 10.00 (n=1×10) |" in (other / "REPORT.md").read_text()
    res = runner.invoke(app, ["report", "--results", str(other), "--out", "REPORT.md"])
    assert res.exit_code == 0 and "| bc |" in (tmp_path / "REPORT.md").read_text()


@pytest.mark.parametrize("case", ["results is a file", "results does not exist", "out is a directory",
                                  "out under a file"])
def test_report_refuses_paths_it_cannot_use_in_one_line(tmp_path, results, case):
    blocker = tmp_path / "a-file"
    blocker.write_text("kept")
    args = {"results is a file": ["--results", str(blocker)],
            "results does not exist": ["--results", str(tmp_path / "no-such-results")],
            "out is a directory": ["--results", str(results), "--out", str(tmp_path)],
            "out under a file": ["--results", str(results), "--out", str(blocker / "REPORT.md")]}[case]
    before = _snapshot(tmp_path)
    res = runner.invoke(app, ["report", *args])
    assert res.exit_code == 2, res.output
    assert len(res.stderr.strip().splitlines()) == 1
    assert any(m in res.stderr for m in ("not a directory", "cannot write", "is a directory", "does not exist"))
    assert _snapshot(tmp_path) == before


def test_every_budgets_own_rl_hyperparameters_pass_the_check_overrides_get():
    """The check refuses what SB3 would; it must not refuse what the project's own budgets and RL setups use."""
    from bench.core.agents import check_hyperparams
    from bench.core.config import budget_names, load_budget
    from bench.core.envs import RL_SETUPS, SPECS

    for name in budget_names():
        budget = load_budget(name)
        for env in SPECS:
            for algo, hp in budget.for_env(env).rl_hyperparams.items():
                check_hyperparams(algo, hp, name)
    for env, spec in SPECS.items():
        check_hyperparams(spec.rl.algo, spec.rl.hyperparams, env)
        check_hyperparams(spec.expert.algo, spec.expert.hyperparams, env)
    for setup in RL_SETUPS.values():
        check_hyperparams(setup.algo, setup.hyperparams, "setup")


def test_a_full_disk_is_one_line_and_exit_2(tmp_path, results, monkeypatch):
    import errno as errno_

    from bench.run import runner as runner_mod

    def full(*args, **kwargs):
        raise OSError(errno_.ENOSPC, "No space left on device", str(results / "runs" / "x" / "record.json"))

    monkeypatch.setattr(runner_mod, "run_grid", full)
    before = _snapshot(results)
    res = runner.invoke(app, ["run", "--methods", "bc", "--envs", "CartPole-v1", "--budget", "smoke",
                              "--results", str(results)])
    assert res.exit_code == 2 and "no space left to write" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert _snapshot(results) == before


@pytest.mark.parametrize("error, message, code", [
    (PermissionError(13, "Permission denied", "RESULTS/runs/bc/locked/record.json"),
     "cannot write RESULTS/runs/bc/locked/record.json: Permission denied", 2),
    (KeyboardInterrupt(), "interrupted; rerun the same command to resume", 130),
])
def test_a_directory_below_results_that_cannot_be_written_and_an_interrupt_are_one_line(
        results, monkeypatch, error, message, code):
    """A permission error anywhere under the results (the up-front probe checks only its top) and SIGINT (Python's
    KeyboardInterrupt): one line on stderr, nothing already written touched."""
    from bench.run import runner as runner_mod

    def fails(*args, **kwargs):
        if isinstance(error, OSError):
            error.filename = error.filename.replace("RESULTS", str(results))
        raise error

    monkeypatch.setattr(runner_mod, "run_grid", fails)
    before = _snapshot(results)
    res = runner.invoke(app, ["run", "--methods", "bc", "--envs", "CartPole-v1", "--budget", "smoke",
                              "--results", str(results)])
    assert res.exit_code == code, res.output
    assert message.replace("RESULTS", str(results)) in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert _snapshot(results) == before


def test_a_report_of_a_read_only_results_tree_writes_its_figures_beside_out(tmp_path, monkeypatch):
    """The results tree can be read but not written (shared read-only): REPORT.md goes to --out and its figures to
    figures/ beside it, with one note; nothing under the results changes."""
    import os

    from fakes import write_record

    results = tmp_path / "shared-results"
    for method, value in (("expert", 500.0), ("random", 20.0), ("bc", 400.0)):
        write_record(results / "runs" / method / "CartPole-v1" / "quick" / "seed0", method, "CartPole-v1", 0, value)
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if str(p).startswith(str(results)) and mode == os.W_OK
                        else real_access(p, mode))
    before = _snapshot(results)
    out = tmp_path / "mine" / "REPORT.md"
    res = runner.invoke(app, ["report", "--results", str(results), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "the figures go to" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert out.exists() and (out.parent / "figures").is_dir()
    assert "](figures/" in out.read_text()
    assert _snapshot(results) == before


def test_a_torch_save_that_fails_on_a_full_disk_is_a_full_disk_and_leaves_no_temp_file(tmp_path, monkeypatch):
    """torch.save reports a full disk as a RuntimeError; atomic_write turns it into ENOSPC (which the CLI prints as
    its one disk-full line) where the disk is full, keeps it otherwise, and removes its temp file either way."""
    import errno as errno_
    import shutil
    from collections import namedtuple

    from bench.core.store import atomic_write

    def torch_save(tmp):
        tmp.write_bytes(b"half")
        raise RuntimeError("[enforce fail at inline_container.cc:603] . unexpected pos 64 vs 0: file write failed")

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**9, 10**9, 0))
    with pytest.raises(OSError) as full:
        atomic_write(tmp_path / "reward.pt", torch_save)
    assert full.value.errno == errno_.ENOSPC and full.value.filename == str(tmp_path / "reward.pt")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**12, 0, 10**12))
    with pytest.raises(RuntimeError, match="file write failed"):
        atomic_write(tmp_path / "reward.pt", torch_save)
    assert list(tmp_path.iterdir()) == []
