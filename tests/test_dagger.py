"""DAgger (methods/dagger.py): imitation's trainer around the `bc` row's learner, with the harness's expert as the
oracle."""

from __future__ import annotations

import shutil

import numpy as np
import torch

from bench.core.demos import collect
from bench.core.envs import get_spec
from methods.base import RunLog, Task
from methods.bc import BCConfig, fit_bc
from methods.dagger import DAggerConfig, train_dagger

BC = {"hidden": 32, "epochs": 3, "steps_per_epoch": 20, "batch_size": 64, "lr": 1e-3}


def _task(expert, tmp_path, episodes=2):
    spec = get_spec("CartPole-v1")
    demos = collect(expert, spec, episodes, list(range(episodes)))
    return Task(spec=spec, demos=demos, baseline=None, device=torch.device("cpu"), workdir=tmp_path, expert=expert)


class Mislabelled:
    """The expert, whose labels are flipped: what the aggregated data would hold if the learner's own actions were
    kept in place of the oracle's (a wrong DAgger)."""

    def __init__(self, expert):
        self.expert = expert

    def act(self, obs):
        return 1 - np.asarray(self.expert.act(obs))


def test_the_dataset_grows_by_the_experts_labels_of_the_learners_own_states(cartpole_pd, tmp_path):
    """With β 0 from round 1 on (`rampdown_rounds` 1), every round after the first rolls out the learner alone, and
    every state it visits joins the data labelled with the expert's action; the data is the demonstrations plus the
    rounds' env steps, and the learner starts as the `bc` row's BC to the step."""
    task = _task(cartpole_pd, tmp_path)
    cfg = DAggerConfig(**BC, total_timesteps=1500, rampdown_rounds=1, rollout_round_min_episodes=1,
                       rollout_round_min_timesteps=200)
    log = RunLog()
    learner, data = train_dagger(task, cfg, 0, log)
    assert data.rounds >= 3 and log.env_steps >= 1500
    assert len(data.obs) == len(task.demos) + log.env_steps
    np.testing.assert_array_equal(data.acts, cartpole_pd.act(data.obs))  # every label is the oracle's
    sizes = [v for _, v in log.curves["dagger_dataset"]]
    assert sizes == sorted(sizes) and sizes[-1] > sizes[0]  # aggregated, never replaced
    seen = {tuple(o) for o in task.demos.obs}
    own = sum(tuple(o) not in seen for o in data.obs)
    # round 0 (β 1) replays the expert from the demonstrations' resets; every later state is the learner's own
    assert own >= sizes[-1] - sizes[0]
    bc_log = RunLog()
    fit_bc(task, BCConfig(**BC), 0, bc_log)
    assert log.curves["loss"] == bc_log.curves["loss"]  # the warm start is the bc row's BC


def test_a_mislabelling_oracle_is_caught(cartpole_pd, tmp_path):
    """The label check above fails when the labels are not the expert's."""
    task = _task(cartpole_pd, tmp_path)
    task = Task(task.spec, task.demos, None, task.device, tmp_path, expert=Mislabelled(cartpole_pd))
    cfg = DAggerConfig(**BC, total_timesteps=500, rampdown_rounds=1, rollout_round_min_episodes=1,
                       rollout_round_min_timesteps=200)
    _, data = train_dagger(task, cfg, 0, RunLog())
    seen = {tuple(o) for o in task.demos.obs}
    new = np.array([tuple(o) not in seen for o in data.obs])
    assert new.sum() >= 500 and np.mean(data.acts[new] == cartpole_pd.act(data.obs[new])) < 0.1


def test_imitations_own_dagger_cross_check_aggregates_its_rounds_and_learns_the_expert(cartpole_pd, tmp_path):
    """The `dagger-imitation` row: imitation's SimpleDAggerTrainer and its own BC, the harness's oracle. Its data
    ends as the demonstrations plus every round's env steps, and the learner drives CartPole as the expert does."""
    from bench.stages.evaluate import evaluate
    from methods import get_method

    task = _task(cartpole_pd, tmp_path)
    method = get_method("dagger-imitation")
    cfg = method.config_cls(total_timesteps=2000, rollout_round_min_episodes=1, n_epochs=3, batch_size=32)
    log = RunLog()
    learned = method.fit(task, cfg, 0, log)
    assert log.metrics["dagger_rounds"] >= 2 and log.env_steps >= 2000
    assert evaluate(learned.policy, task.spec, 3, seed=0).mean > 400


def test_rounds_a_killed_run_left_in_the_scratch_directory_never_join_a_reruns_data(cartpole_pd, tmp_path):
    """imitation's trainer aggregates every file under a round's directory: a killed run's rounds left in work/
    would be read again by the rerun (seen: a killed dagger-imitation run left rounds 0-4). The rerun's data is the
    demonstrations plus its own env steps, as in a clean directory."""
    task = _task(cartpole_pd, tmp_path)
    cfg = DAggerConfig(**BC, total_timesteps=600, rampdown_rounds=1, rollout_round_min_episodes=1,
                       rollout_round_min_timesteps=200)
    train_dagger(task, cfg, 0, RunLog())
    left = tmp_path / "dagger" / "demos"
    for round_dir in sorted(left.iterdir()):  # the first run's rounds, copied under new names as a second run's
        for f in list(round_dir.iterdir()):  # each a saved dataset: a directory
            shutil.copytree(f, round_dir / f"killed-{f.name}")
    log = RunLog()
    _, data = train_dagger(task, cfg, 0, log)
    assert len(data.obs) == len(task.demos) + log.env_steps
