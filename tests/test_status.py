"""`bench status` lists the resumable work a kill left behind, from the real checkpoint files."""

from __future__ import annotations

import json

import pytest
import torch
from test_rl import _kill_after, _KilledAt, _Survive
from toy_tasks import ChainLMDP
from typer.testing import CliRunner

from bench import resumable
from bench.cli import app
from bench.envs import AlgoSpec, get_spec
from bench.rl import train_on_reward
from bench.status import unfinished
from methods import get_method
from methods.base import RunLog, Task


class _DieAt(RunLog):
    def log(self, step: int, **values: float) -> None:
        if "stage2_loss_d" in values and step == 20:
            raise KeyboardInterrupt
        super().log(step, **values)


def test_status_shows_killed_reward_learning_and_rl(tmp_path, monkeypatch):
    results = tmp_path / "results"
    run = results / "runs" / "logreg-irl" / "CartPole-v1" / "smoke" / "seed0-abc"
    mdp = ChainLMDP()
    task = Task(get_spec("CartPole-v1"), mdp.sample(mdp.u_star, 20, 10, seed=0), mdp.sample(mdp.p_bar, 20, 10, 1),
                torch.device("cpu"), run / "work")
    method = get_method("logreg-irl")
    cfg = method.config_cls(hidden=16, epochs_stage1=1, steps_per_epoch_stage1=30, epochs_stage2=1,
                            steps_per_epoch_stage2=30, batch_size=32, checkpoint_every=10)
    with pytest.raises(KeyboardInterrupt):
        method.fit(task, cfg, 0, _DieAt())

    rl_run = results / "runs" / "constant" / "CartPole-v1" / "smoke" / "seed0-def"
    monkeypatch.setattr(resumable, "MIN_CHECKPOINT_STEPS", 0)
    with pytest.raises(_KilledAt):
        train_on_reward(get_spec("CartPole-v1"), _Survive(), 2048, seed=0, on_progress=_kill_after(1024),
                        algo=AlgoSpec("PPO", 2048, hyperparams={"n_steps": 128, "batch_size": 64}),
                        checkpoint=rl_run / "work" / "rl")

    finished = results / "runs" / "solo-irl" / "CartPole-v1" / "smoke" / "seed0-ghi"
    (finished / "work").mkdir(parents=True)
    torch.save({}, finished / "work" / "solo_irl.pt")
    (finished / "record.json").write_text(json.dumps({}))  # finished runs are not listed
    broken = results / "runs" / "solo-irl" / "CartPole-v1" / "smoke" / "seed1-jkl" / "work"
    broken.mkdir(parents=True)
    (broken / "solo_irl.pt").write_bytes(b"half a file")

    rows = {u.where: u for u in unfinished(results)}
    assert set(rows) == {str(p.relative_to(results)) for p in (run, rl_run, broken.parent)}
    learning = rows[str(run.relative_to(results))]
    assert (learning.kind, learning.stage, learning.done, learning.total) == ("reward learning", "stage2", 50, 60)
    assert learning.wall_s > 0
    rl = rows[str(rl_run.relative_to(results))]
    assert rl.kind == "RL" and 0 < rl.done <= 1024 and rl.total == 2048
    assert rows[str(broken.parent.relative_to(results))].problem.startswith("unreadable checkpoint solo_irl.pt")

    out = CliRunner().invoke(app, ["status", "--results", str(results)])
    assert out.exit_code == 0, out.output
    assert "stage2" in out.output and "(83%)" in out.output and "unreadable" in out.output


def test_status_of_an_empty_results_dir(tmp_path):
    out = CliRunner().invoke(app, ["status", "--results", str(tmp_path)])
    assert out.exit_code == 0 and "no unfinished work" in out.output
