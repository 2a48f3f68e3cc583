"""Expert training resumes after a kill -9 where it stopped."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from stable_baselines3 import PPO

from bench.core.config import load_budget
from bench.core.envs import get_spec
from bench.stages.experts import expert_key


@pytest.mark.slow
def test_killed_expert_training_resumes(tmp_path):
    results = tmp_path / "results"
    args = [sys.executable, "-m", "bench.cli", "experts", "train", "CartPole-v1", "--budget", "smoke",
            "--results", str(results), "--set", "expert_timesteps=20000"]
    env = {**os.environ, "CI": "true", "BENCH_THREADS": "1"}
    # 20k steps: checkpoints every 1000 steps; kill after the first one lands.
    key = expert_key(get_spec("CartPole-v1"), load_budget("smoke", {"expert_timesteps": 20_000}))
    progress = key.dir(results) / "checkpoint" / "progress.json"
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not progress.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert progress.exists(), proc.stderr.read().decode() if proc.poll() is not None else "no checkpoint in 120 s"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = json.loads(progress.read_text())["num_timesteps"]
    assert 0 < killed_at < 20_000
    res = subprocess.run(args, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    card = json.loads((key.dir(results) / "scorecard.json").read_text())
    assert card["resumed_at_step"] >= killed_at and card["timesteps"] == 20_000
    assert not (key.dir(results) / "checkpoint").exists()
    finished = PPO.load(key.dir(results) / "model.zip", device="cpu")
    assert not finished.policy.optimizer.state, "a finished expert keeps no Adam moments"


def test_selection_scores_candidates_on_seeds_no_run_uses_and_lists_their_falls(tmp_path):
    import numpy as np

    from bench.core.seeding import (
        BASELINE_SEED_BASE,
        DEMO_SEED_BASE,
        EVAL_SEED_BASE,
        HELD_OUT_SEED_BASE,
        SELECTION_SEED_BASE,
    )
    from bench.stages.experts import selection_card, train_expert

    spec = get_spec("CartPole-v1")
    key = expert_key(spec, load_budget("smoke"))
    train_expert(key, tmp_path, eval_episodes=3)
    card = selection_card(key, tmp_path, n_episodes=6)
    sel = card["selection"]
    assert sel["first_seed"] == SELECTION_SEED_BASE and sel["n_episodes"] == 6
    used = (EVAL_SEED_BASE, DEMO_SEED_BASE, BASELINE_SEED_BASE, HELD_OUT_SEED_BASE)
    assert all(abs(SELECTION_SEED_BASE - base) >= 1_000_000 for base in used)
    ended = [i for i, t in enumerate(sel["terminated"]) if t]
    assert [f["seed"] for f in sel["falls"]] == [SELECTION_SEED_BASE + i for i in ended]
    env = spec.make()
    for fall in sel["falls"]:  # the initial state recorded is the one that seed resets to
        np.testing.assert_allclose(env.reset(seed=fall["seed"])[0], fall["initial_obs"])
        assert fall["length"] < 500
    assert json.loads((key.dir(tmp_path) / "scorecard.json").read_text())["selection"] == sel
    assert card["eval"]["n_episodes"] == 3  # the training-time card is kept beside it
