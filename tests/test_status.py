"""`bench status` lists the resumable work a kill left behind, from the real checkpoint files."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from test_rl import _kill_after, _KilledAt, _Survive
from toy_tasks import ChainLMDP, ring, toy_spec
from typer.testing import CliRunner

from bench.cli import app
from bench.core import demos as demos_mod
from bench.core.config import load_budget
from bench.core.envs import AlgoSpec, get_spec
from bench.run.inputs import diagnostic_files
from bench.run.status import diagnose, unfinished
from bench.stages import resumable
from bench.stages.diagnostics import auc
from bench.stages.rl import train_on_reward
from methods import get_method
from methods.base import RunLog, Task
from methods.lmdp import eval_forward, scalar_net
from methods.nets import PAPER_DROPOUT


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
    assert rl.kind == "RL" and 0 < rl.done <= 1024 and rl.total == 2048 and rl.stage == "RL, exact resume"
    assert rows[str(broken.parent.relative_to(results))].problem.startswith("unreadable checkpoint solo_irl.pt")

    out = CliRunner().invoke(app, ["status", "--results", str(results)])
    assert out.exit_code == 0, out.output
    assert "stage2" in out.output and "(83%)" in out.output and "unreadable" in out.output

    # the learner's run moves on to RL: its last reward-learning checkpoint stays, but RL is the stage running
    shutil.copytree(rl_run / "work" / "rl", run / "work" / "rl")
    rows = {u.where: u for u in unfinished(results)}
    assert rows[str(run.relative_to(results))].kind == "RL"
    assert [u.kind for u in unfinished(results) if u.where == str(run.relative_to(results))] == ["RL"]
    (rl_run / "work" / "rl" / resumable.ENVS).unlink()  # a checkpoint from before the envs were kept
    assert {u.where: u for u in unfinished(results)}[str(rl_run.relative_to(results))].stage == (
        "RL, envs reset on resume")


def test_status_of_an_empty_results_dir(tmp_path):
    out = CliRunner().invoke(app, ["status", "--results", str(tmp_path)])
    assert out.exit_code == 0 and "no unfinished work" in out.output


@pytest.mark.parametrize("name", ["solo-irl", "solo-irl-norm"])
@pytest.mark.parametrize("masks", ["torch", "bits16"])
def test_eval_forward_from_a_state_dict_is_the_networks_eval_forward(name, masks):
    method = get_method(name)
    cfg = method.config_cls(hidden=32, gen_hidden=32, gen_latent=8, disc_dropout=PAPER_DROPOUT, dropout_masks=masks,
                            epochs_stage1=1, epochs_stage2=1, steps_per_epoch_stage1=3, steps_per_epoch_stage2=3,
                            batch_size=64, lr_f=1e-2, lr_r=1e-2, lr_v=1e-2)
    reward = method.fit(Task(toy_spec(0.3), ring(5, 20, seed=0), None, torch.device("cpu"), None), cfg, 0,
                        RunLog()).reward
    x = torch.as_tensor(np.random.default_rng(1).normal(0, 2, (50, 2)), dtype=torch.float32)
    for net in (reward.f, reward.r, reward.v):  # in eval mode, as StateReward keeps them
        with torch.no_grad():
            expected = net(x).squeeze(-1)
        assert expected.std() > 0
        torch.testing.assert_close(eval_forward(net.state_dict())(x), expected, rtol=1e-5, atol=1e-6)


class _DieInStage2(RunLog):
    def log(self, step: int, **values: float) -> None:
        if "stage2_loss_d" in values and step == 20:
            raise KeyboardInterrupt
        super().log(step, **values)


_SMALL_SOLO = dict(hidden=32, gen_hidden=32, gen_latent=8, epochs_stage1=1, steps_per_epoch_stage1=30,
                   epochs_stage2=1, steps_per_epoch_stage2=30, batch_size=64, checkpoint_every=10,
                   lr_f=1e-3, lr_r=1e-3, lr_v=1e-3)


def _solo_killed_in_stage2(results: Path) -> Path:
    """A small SOLO-IRL fit on CartPole under the smoke budget's run path, killed in stage 2; its run dir."""
    spec = get_spec("CartPole-v1")
    run = results / "runs" / "solo-irl" / "CartPole-v1" / "smoke" / "seed0-abc"
    task = Task(spec, demos_mod.collect_baseline(spec, 10, seed=0), None, torch.device("cpu"), run / "work")
    method = get_method("solo-irl")
    with pytest.raises(KeyboardInterrupt):
        method.fit(task, method.config_cls(**_SMALL_SOLO), 0, _DieInStage2())
    return run


def test_status_diagnose_scores_a_running_fit_from_its_checkpoint(tmp_path):
    results = tmp_path / "results"
    spec = get_spec("CartPole-v1")
    run = _solo_killed_in_stage2(results)
    cfg = get_method("solo-irl").config_cls(**_SMALL_SOLO)
    (row,) = unfinished(results)
    held_out_file, random_file = diagnostic_files("CartPole-v1", load_budget("smoke"), results)
    assert diagnose(results, row).startswith(f"no {held_out_file.relative_to(results)} yet")

    held_out, random = demos_mod.collect_baseline(spec, 3, seed=1), demos_mod.collect_baseline(spec, 30, seed=2)
    held_out.save(held_out_file)
    random.save(random_file)
    state = torch.load(run / "work" / "solo_irl.pt", weights_only=True)["modules"]
    expected = {}
    for name in ("f", "r"):  # the networks as the fit built them, restored from the checkpoint, in eval mode
        net = scalar_net(4, 32, cfg.disc_dropout, cfg.dropout_masks)
        net.load_state_dict(state[name])
        with torch.no_grad():
            scores = [net.eval()(torch.as_tensor(d.obs)).squeeze(-1).numpy() for d in (held_out, random)]
        expected[name] = auc(*scores)
    assert diagnose(results, row) == pytest.approx(expected, abs=1e-9)

    out = CliRunner().invoke(app, ["status", "--diagnose", "--results", str(results)])
    assert out.exit_code == 0, out.output
    assert f"{expected['f']:.3f}" in out.output and f"{expected['r']:.3f}" in out.output


def test_status_diagnose_names_the_command_that_collects_the_states_it_needs(tmp_path):
    """On a fresh checkout the git-ignored paper-budget states are missing: the command the message names must
    collect what `diagnose` scores on (here under the smoke budget, whose expert it trains in seconds)."""
    results = tmp_path / "results"
    _solo_killed_in_stage2(results)
    (row,) = unfinished(results)
    message = diagnose(results, row)
    assert isinstance(message, str)
    command = message.split("`")[1]
    assert command == "bench demos CartPole-v1 --budget smoke --protocol paper"
    out = CliRunner().invoke(app, [*command.split()[1:], "--results", str(results)])
    assert out.exit_code == 0, out.output
    scores = diagnose(results, row)
    assert set(scores) == {"f", "r"} and all(0.0 <= v <= 1.0 for v in scores.values())


def test_status_diagnose_reads_a_fixed_protocol_run_against_that_protocols_states(tmp_path):
    """The run path has no protocol; the run's logged attempts do, and diagnose then wants the fixed-env files."""
    import json

    from bench.run.pipeline import ATTEMPTS

    results = tmp_path / "results"
    run = _solo_killed_in_stage2(results)
    (run / "work" / ATTEMPTS).write_text(json.dumps([{"git_commit": None, "git_dirty": None,
                                                      "started_at": "2026-12-15T00:00:00+00:00",
                                                      "protocol": "fixed"}]))
    (row,) = unfinished(results)
    message = diagnose(results, row)
    fixed_held_out, _ = diagnostic_files("CartPole-v1", load_budget("smoke", {"protocol": "fixed"}), results)
    assert message.startswith(f"no {fixed_held_out.relative_to(results)} yet") and "-fixed-" in message
    assert message.endswith("`bench demos CartPole-v1 --budget smoke --protocol fixed` collects it")


def test_a_run_path_parses_back_into_what_composed_it():
    from pathlib import Path

    from bench.core.store import RunPath, run_dir

    path = run_dir(Path("results"), "solo-irl", "CartPole-v1", "quick", 12, "ab12cd34ef").relative_to("results")
    assert RunPath.parse(path) == RunPath("solo-irl", "CartPole-v1", "quick", 12, "ab12cd34ef")
    with pytest.raises(ValueError, match="not a run directory"):
        RunPath.parse(Path("runs/solo-irl/CartPole-v1/quick/latest"))


def test_status_shows_a_killed_gail_run_at_its_last_saved_round(tmp_path, monkeypatch, cartpole_demos):
    from bench.core.config import build_config
    from methods import adversarial

    results = tmp_path / "results"
    run = results / "runs" / "gail" / "CartPole-v1" / "smoke" / "seed0-abc"
    cfg = build_config(adversarial.AdversarialConfig, {**load_budget("smoke").method_overrides("gail"),
                                                       "total_timesteps": 768, "checkpoint_rounds": 1}, where="gail")
    save = adversarial.RoundCheckpoint.save

    def save_then_kill(self, trainer, log, rounds):
        save(self, trainer, log, rounds)
        raise KeyboardInterrupt

    monkeypatch.setattr(adversarial.RoundCheckpoint, "save", save_then_kill)
    with pytest.raises(KeyboardInterrupt):
        adversarial.train_adversarial("gail", Task(get_spec("CartPole-v1"), cartpole_demos, None,
                                                   torch.device("cpu"), run / "work"), cfg, 0, RunLog())
    [row] = unfinished(results)
    assert (row.kind, row.where, row.stage, row.done, row.total) == (
        "adversarial", str(run.relative_to(results)), "round 1, exact resume", 256, 768)
    assert row.wall_s > 0 and row.problem is None
    (run / "work" / "rl").mkdir()  # AIRL-transfer after its rounds: RL is the stage running, not the rounds
    (run / "work" / "rl" / "progress.json").write_text(json.dumps({"num_timesteps": 10, "total_timesteps": 20,
                                                                    "wall_s": 1.0}))
    assert [(u.kind, u.stage) for u in unfinished(results)] == [("RL", "RL, envs reset on resume")]
