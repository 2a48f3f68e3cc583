"""Expert training resumes after a kill -9 where it stopped."""

import json
import os
import signal
import subprocess
import sys
import time

from stable_baselines3 import PPO

from bench.config import load_budget
from bench.envs import get_spec
from bench.experts import expert_key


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
