"""RED, GAIL, AIRL and the constant control behind the same interface, on the installed stack."""

from __future__ import annotations

from importlib.metadata import version

import numpy as np
import pytest
import torch
from conftest import CartPolePD
from packaging.version import Version

from bench.core import demos
from bench.core.config import build_config, load_budget
from bench.core.envs import get_spec
from bench.stages.diagnostics import auc
from bench.stages.evaluate import evaluate
from methods import get_method
from methods.base import RunLog, Task, report_info

CART = get_spec("CartPole-v1")


def test_stack_was_not_downgraded_by_imitation():
    assert Version(version("gymnasium")) >= Version("1.0")  # imitation 1.0.1 would pin 0.29 (no Hopper-v5)
    assert Version(version("stable-baselines3")) >= Version("2.9")
    assert version("imitation") == "1.0.1"
    from imitation.algorithms.adversarial.airl import AIRL  # noqa: F401  imports on this stack
    from imitation.algorithms.adversarial.gail import GAIL  # noqa: F401


def test_red_rewards_expert_pairs_above_random_ones(tmp_path, cartpole_demos):
    held_out = demos.collect(CartPolePD(), CART, 2, seeds=[777, 778])
    random = demos.collect_baseline(CART, 20, seed=0)
    red = get_method("red")
    log = RunLog()
    learned = red.fit(Task(CART, cartpole_demos, None, torch.device("cpu"), tmp_path), red.config_cls(epochs=10),
                      0, log)
    reward = learned.reward
    assert auc(reward.reward(held_out.obs, held_out.acts, None), reward.reward(random.obs, random.acts, None)) >= 0.9
    losses = [v for _, v in log.curves["loss"]]
    assert losses[-1] < 0.1 * losses[0]
    r = reward.reward(cartpole_demos.obs, cartpole_demos.acts, None)
    assert np.all((r > 0) & (r <= 1))


def test_red_sigma_is_one_over_the_median_error_of_transitions_or_of_distinct_pairs():
    """Four copies of one pair fitted almost exactly (an absorbing state) and three other pairs, one of them with the
    copies' error: over transitions the median is that error; over distinct pairs each pair counts once (not each
    error value, nor only the pairs seen once)."""
    from methods.red import median_sigma

    pairs = np.array([[0.0, 1.0]] * 4 + [[1.0, 1.0], [2.0, 0.0], [3.0, 0.0]])
    errors = np.array([1e-8] * 4 + [1e-8, 3.0, 5.0])
    assert median_sigma(errors, pairs, "transitions") == pytest.approx(1e8)
    # median(1e-8, 1e-8, 3, 5) = 1.5 + 5e-9; by error values it would be 3, over the pairs seen once 3 as well
    assert median_sigma(errors, pairs, "distinct_pairs") == pytest.approx(1 / 1.5)


def test_red_target_network_stays_fixed(tmp_path, cartpole_demos):
    """The target f is the random network it was initialised as, weight for weight, after the predictor trained
    (RED's TF1 code also updated it through a variable-scope match)."""
    from methods.red import _Features, _mlp

    red = get_method("red")
    cfg = red.config_cls(epochs=3)
    learned = red.fit(Task(CART, cartpole_demos, None, torch.device("cpu"), tmp_path), cfg, 3, RunLog())
    torch.manual_seed(3)  # what fit does before it builds the target, its first network
    n_in = _Features(CART.spaces[1], cfg.state_only).dim(CART.obs_dim)
    initial = _mlp(n_in, cfg.width, 4, cfg.out_dim)
    trained = learned.reward.target.state_dict()
    assert trained.keys() == initial.state_dict().keys()
    assert all(torch.equal(v, trained[k]) for k, v in initial.state_dict().items())
    assert not all(torch.equal(v, learned.reward.predictor.state_dict()[k])  # the predictor did train
                   for k, v in _mlp(n_in, cfg.width, 1, cfg.out_dim).state_dict().items())


def test_constant_control_learns_to_survive():
    """+1 per step and CartPole's early termination: surviving is the whole task, no demonstrations needed. A
    short PPO run on it keeps the pole up several times longer than a random policy does."""
    from bench.core.policies import RandomPolicy
    from bench.stages.rl import train_on_reward

    learned = get_method("constant").fit(None, get_method("constant").config_cls(), 0, RunLog())
    run = train_on_reward(CART, learned.reward, timesteps=20_000, seed=0)
    assert run.env_steps >= 20_000 and run.curve
    trained = evaluate(run.policy, CART, 10, seed=0)
    random = evaluate(RandomPolicy(CART.spaces[1], 0), CART, 10, seed=0)
    assert np.mean(trained.lengths) > 3 * np.mean(random.lengths), (trained.lengths, random.lengths)


def test_env_reward_control_trains_on_the_env_reward():
    """The RL-budget ceiling: RL keeps the env's reward (EnvReward.reward would raise if it were asked)."""
    from bench.stages.reward_env import AsTrained
    from bench.stages.rl import train_on_reward

    learned = get_method("env-reward").fit(None, get_method("env-reward").config_cls(), 0, RunLog())
    with pytest.raises(NotImplementedError):
        learned.reward.reward(np.zeros((1, 4)), None, np.zeros((1, 4)))
    run = train_on_reward(CART, AsTrained(learned.reward, learned.reward_source), timesteps=2048, seed=0)
    assert run.env_steps >= 2048 and run.curve


@pytest.mark.parametrize("name", ["gail", "airl", "airl-transfer"])
def test_adversarial_methods_train_on_this_stack(tmp_path, cartpole_demos, name):
    method = get_method(name)
    cfg = build_config(method.config_cls, load_budget("smoke").method_overrides(name), where=name)
    log = RunLog()
    learned = method.fit(Task(CART, cartpole_demos, None, torch.device("cpu"), tmp_path), cfg, 0, log)
    assert log.env_steps >= cfg.total_timesteps // 2
    if name == "airl-transfer":
        r = learned.reward.reward(cartpole_demos.obs[:10], cartpole_demos.acts[:10], cartpole_demos.next_obs[:10])
        assert r.shape == (10,) and np.all(np.isfinite(r))
    else:
        assert evaluate(learned.policy, CART, 2, seed=0).returns.shape == (2,)


@pytest.mark.slow
def test_every_method_runs_the_smoke_pipeline_on_a_discrete_and_a_continuous_env(tmp_path):
    from methods import available

    _smoke_pipeline(list(available()), tmp_path)


def test_a_policy_method_and_a_reward_method_run_the_smoke_pipeline_on_a_discrete_and_a_continuous_env(tmp_path):
    """The fast set's share of the test above: BC (a policy) and RED (a reward, then RL on it)."""
    _smoke_pipeline(["bc", "red"], tmp_path)


def _smoke_pipeline(names: list[str], tmp_path) -> None:
    from bench.run.runner import Grid, run_grid
    from methods import available

    records = run_grid(Grid(names, ["CartPole-v1", "Pendulum-v1"], [0], load_budget("smoke"), tmp_path))
    done = {(r.method, r.env) for r in records}
    assert done == {(m, e) for m in [*names, "expert", "random"] for e in ("CartPole-v1", "Pendulum-v1")}
    for r in records:
        assert np.isfinite(r.score)
        d = r.diagnostics
        if r.method in available() and report_info(available()[r.method]).diagnosed:
            assert r.cost.rl.env_steps >= 1000  # RL ran on the learned reward
            assert r.cost.rl.tally.steps == r.cost.rl.env_steps and r.cost.rl.tally.absorbing_steps == 0
            if r.method == "constant":  # RL was paid the learned reward on every step it took
                assert r.cost.rl.tally.reward_mean_live == pytest.approx(1.0)
            assert d.auc_reward_expert_vs_random is not None
            if r.method == "constant":
                assert d.spearman_reward_distance is None  # no ranking to correlate
            else:
                assert -1 <= d.spearman_reward_distance <= 1
        if r.method == "env-reward":
            assert r.cost.rl.env_steps >= 1000 and d.auc_reward_expert_vs_random is None
        if r.method in ("gail", "airl", "airl-transfer"):
            assert r.cost.reward_or_policy_learning.env_steps > 0


@pytest.mark.parametrize("name", ["gail", "airl"])
def test_generator_named_by_an_rl_setup_trains_behind_vecnormalize_with_the_discriminator_on_raw_states(
        tmp_path, name):
    """`generator = "ppo-normalized"`: the generator is the RL stage's PPO (settings, 4 envs) behind VecNormalize,
    above imitation's reward wrapper; the discriminator's buffer stays in raw states; AIRL's log π(a|s) and the
    evaluated policy see raw observations through the generator's statistics."""
    from stable_baselines3.common.vec_env import VecNormalize

    from bench.core.envs import rl_setup
    from methods.adversarial import AdversarialConfig, generator_policy, train_adversarial

    spec = get_spec("Pendulum-v1")
    demos_ = demos.collect_baseline(spec, 2, seed=0)  # any state-action pairs: the structure is what is tested
    cfg = AdversarialConfig(generator="ppo-normalized", total_timesteps=8192, demo_batch_size=256)
    log = RunLog()
    trainer = train_adversarial(name, Task(spec, demos_, None, torch.device("cpu"), tmp_path), cfg, 0, log)
    learner, setup = trainer.gen_algo, rl_setup("ppo-normalized")
    assert log.env_steps >= 8192 and learner.n_envs == setup.n_envs == 4
    assert (learner.n_steps, learner.batch_size, learner.n_epochs, learner.gamma, learner.gae_lambda) == (
        2048, 64, 10, 0.99, 0.95)
    assert learner.learning_rate == setup.hyperparams["learning_rate"]
    norm = learner.get_vec_normalize_env()
    assert isinstance(norm, VecNormalize) and not norm.training and norm.obs_rms.count >= 8192
    # The generator learned from normalised observations; the discriminator's buffer holds raw ones.
    seen = learner.rollout_buffer.observations.reshape(-1, 3)
    assert not np.allclose(seen[:, 0] ** 2 + seen[:, 1] ** 2, 1.0, rtol=1e-3)
    sample = trainer._gen_replay_buffer.sample(256)
    raw, acts = np.array(sample.obs, dtype=np.float32), np.array(sample.acts, dtype=np.float32)
    np.testing.assert_allclose(raw[:, 0] ** 2 + raw[:, 1] ** 2, 1.0, rtol=1e-5)
    # AIRL's log π(a|s) on raw states is the policy's on their normalised form.
    logp = trainer._get_log_policy_act_prob(torch.as_tensor(raw), torch.as_tensor(acts))
    with torch.no_grad():
        _, expected, _ = learner.policy.evaluate_actions(torch.as_tensor(norm.normalize_obs(raw)), torch.as_tensor(acts))
        _, on_raw, _ = learner.policy.evaluate_actions(torch.as_tensor(raw), torch.as_tensor(acts))
    torch.testing.assert_close(logp, expected)
    assert not torch.allclose(logp, on_raw)
    # The evaluated policy takes raw observations and acts as the model on normalised ones; acting moves no statistic.
    policy, count = generator_policy(trainer), norm.obs_rms.count
    obs = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 4.0], [-1.0, 0.0, -6.0]], dtype=np.float32)
    np.testing.assert_allclose(policy.act(obs), learner.predict(norm.normalize_obs(obs), deterministic=True)[0])
    assert not np.allclose(learner.predict(obs, deterministic=True)[0], policy.act(obs))
    assert norm.obs_rms.count == count


def test_generator_setup_and_its_own_ppo_fields_do_not_mix():
    from bench.core.errors import BenchError
    from methods.adversarial import AdversarialConfig

    with pytest.raises(BenchError, match="drop n_envs, learning_rate"):
        build_config(AdversarialConfig, {"generator": "ppo-normalized", "n_envs": 2, "learning_rate": 1e-3}, "gail")
    with pytest.raises(BenchError, match="unknown RL setup 'sac-magic'"):
        build_config(AdversarialConfig, {"generator": "sac-magic"}, "gail")
    default = AdversarialConfig().generator_setup()  # without a setup: imitation's CartPole example, as before
    assert (default.n_envs, default.normalize, default.hyperparams["gamma"]) == (8, False, 0.95)


class _KilledAfterRound(Exception):
    pass


def _adam_moments(opt: torch.optim.Optimizer) -> dict:
    return {f"{i}.{k}": v.clone() for i, st in opt.state_dict()["state"].items() for k, v in st.items()
            if torch.is_tensor(v)}


@pytest.mark.parametrize("name", ["gail", "airl"])
def test_a_killed_adversarial_run_resumes_from_its_last_round_with_every_state_restored(
        tmp_path, cartpole_demos, monkeypatch, name):
    """Killed after round 2 of 3 (checkpoint every round), rerun: round 3 is the only one trained again, from the
    generator, discriminator, optimisers, replay buffer and step counters round 2 ended with."""
    from methods import adversarial

    cfg = build_config(adversarial.AdversarialConfig, {**load_budget("smoke").method_overrides(name),
                                                       "total_timesteps": 768, "checkpoint_rounds": 1}, where=name)
    task = Task(CART, cartpole_demos, None, torch.device("cpu"), tmp_path)
    saved: dict = {}
    save = adversarial.RoundCheckpoint.save

    def save_then_kill(self, trainer, log, rounds):
        save(self, trainer, log, rounds)
        saved[rounds] = {"reward_net": {k: v.clone() for k, v in trainer._reward_net.state_dict().items()},
                         "policy": {k: v.clone() for k, v in trainer.gen_algo.policy.state_dict().items()},
                         "disc_opt": _adam_moments(trainer._disc_opt),
                         "gen_opt": _adam_moments(trainer.gen_algo.policy.optimizer),
                         "disc_step": trainer._disc_step, "steps": trainer.gen_algo.num_timesteps,
                         "buffer": trainer._gen_replay_buffer._buffer._arrays["obs"].copy()}
        if rounds == 2:
            raise _KilledAfterRound

    monkeypatch.setattr(adversarial.RoundCheckpoint, "save", save_then_kill)
    with pytest.raises(_KilledAfterRound):
        adversarial.train_adversarial(name, task, cfg, 0, RunLog())
    assert sorted(saved) == [1, 2] and saved[2]["steps"] == 512

    restored = {}
    restore = adversarial.RoundCheckpoint.restore

    def restore_and_look(self, trainer, log):
        done = restore(self, trainer, log)
        restored.update(done=done, reward_net={k: v.clone() for k, v in trainer._reward_net.state_dict().items()},
                        policy={k: v.clone() for k, v in trainer.gen_algo.policy.state_dict().items()},
                        disc_opt=_adam_moments(trainer._disc_opt),
                        gen_opt=_adam_moments(trainer.gen_algo.policy.optimizer), disc_step=trainer._disc_step, steps=trainer.gen_algo.num_timesteps,
                        buffer=trainer._gen_replay_buffer._buffer._arrays["obs"].copy())
        return done

    monkeypatch.setattr(adversarial.RoundCheckpoint, "restore", restore_and_look)
    log = RunLog()
    trainer = adversarial.train_adversarial(name, task, cfg, 0, log)
    assert restored["done"] == 2 and restored["steps"] == 512 and restored["disc_step"] == saved[2]["disc_step"] > 0
    for part in ("reward_net", "policy", "disc_opt", "gen_opt"):
        assert restored[part].keys() == saved[2][part].keys() and restored[part]
        assert all(torch.equal(restored[part][k], v) for k, v in saved[2][part].items()), part
    np.testing.assert_array_equal(restored["buffer"], saved[2]["buffer"])
    assert log.env_steps == trainer.gen_algo.num_timesteps == 768  # one more round, not three
    assert trainer._disc_step == saved[2]["disc_step"] * 3 // 2


def test_checkpointing_an_adversarial_run_changes_nothing_it_learns(tmp_path, cartpole_demos):
    from methods import adversarial

    def policy_after(checkpoint_rounds: int, where: str) -> dict:
        cfg = build_config(adversarial.AdversarialConfig, {**load_budget("smoke").method_overrides("gail"),
                                                           "total_timesteps": 768,
                                                           "checkpoint_rounds": checkpoint_rounds}, where="gail")
        task = Task(CART, cartpole_demos, None, torch.device("cpu"), tmp_path / where)
        return adversarial.train_adversarial("gail", task, cfg, 0, RunLog()).gen_algo.policy.state_dict()

    with_checkpoints, without = policy_after(1, "a"), policy_after(0, "b")
    assert (tmp_path / "a" / "gail" / "checkpoint.pt").exists() and not list((tmp_path / "b" / "gail").glob("*.pt"))
    assert all(torch.equal(v, without[k]) for k, v in with_checkpoints.items())


def test_a_generator_budget_shorter_than_one_round_is_refused_in_one_line():
    from bench.core.errors import BenchError
    from methods.adversarial import AdversarialConfig

    with pytest.raises(BenchError, match="total_timesteps 4096 is less than one round of the generator .8192"):
        build_config(AdversarialConfig, {"generator": "ppo-normalized", "total_timesteps": 4096}, "gail")
    with pytest.raises(BenchError, match="less than one round of the generator .256"):
        build_config(AdversarialConfig, {"n_envs": 2, "n_steps": 128, "total_timesteps": 255}, "gail")
    assert AdversarialConfig(n_envs=2, n_steps=128, total_timesteps=256).round_steps() == 256


def _train_killed_after(name, task, cfg, kill_after: int | None, monkeypatch, drop_envs: bool = False):
    """GAIL/AIRL through `train_adversarial`, killed after saving round `kill_after` (None: never), then rerun;
    the trainer and log of the run that finished."""
    from methods import adversarial

    save = adversarial.RoundCheckpoint.save

    def save_then_kill(self, trainer, log, rounds):
        save(self, trainer, log, rounds)
        if rounds == kill_after:
            if drop_envs:  # a checkpoint as they were before they held the envs
                state = torch.load(self.path, weights_only=True)
                torch.save({k: v for k, v in state.items() if k != "envs"}, self.path)
            raise _KilledAfterRound

    with monkeypatch.context() as m:
        m.setattr(adversarial.RoundCheckpoint, "save", save_then_kill)
        if kill_after is not None:
            with pytest.raises(_KilledAfterRound):
                adversarial.train_adversarial(name, task, cfg, 0, RunLog())
        log = RunLog()
        return adversarial.train_adversarial(name, task, cfg, 0, log), log


@pytest.mark.parametrize("name, case", [("gail", "CartPole"), ("airl", "CartPole"),
                                        ("gail", "a fall bootstrapped, behind VecNormalize")])
def test_a_killed_adversarial_run_resumed_equals_the_uninterrupted_run(tmp_path, cartpole_demos, monkeypatch,
                                                                       name, case):
    """Bit for bit, generator and discriminator: the envs go on mid-episode with imitation's buffer of their
    episodes, SB3 steps on from its last observations, and the demonstrations' batches continue their epoch.
    A checkpoint without the envs (as before) resumes from a reset: not equal, and its record says so."""
    from test_absorbing import _spec

    from bench.core.envs import AlgoSpec
    from methods import adversarial

    if case == "CartPole":
        cfg = build_config(adversarial.AdversarialConfig, {**load_budget("smoke").method_overrides(name),
                                                           "total_timesteps": 768, "checkpoint_rounds": 1}, where=name)
        spec, data = CART, cartpole_demos
    else:
        cfg = adversarial.AdversarialConfig(n_envs=2, n_steps=30, batch_size=30, total_timesteps=180,
                                            demo_batch_size=12, gen_replay_buffer_capacity=60,
                                            generator_absorbing="bootstrapped", checkpoint_rounds=1)
        normalized = AlgoSpec("PPO", 180, n_envs=2, normalize=True,
                              hyperparams={"n_steps": 30, "batch_size": 30, "n_epochs": 2, "gamma": 0.9})
        monkeypatch.setattr(adversarial.AdversarialConfig, "generator_setup", lambda self: normalized)
        spec = _spec(5)
        data = demos.collect_baseline(spec, 3, seed=0)

    def run(where, **kill):
        trainer, log = _train_killed_after(name, Task(spec, data, None, torch.device("cpu"), tmp_path / where),
                                           cfg, monkeypatch=monkeypatch, **kill)
        buffer = trainer._gen_replay_buffer._buffer
        return ({k: v.clone() for k, v in trainer.gen_algo.policy.state_dict().items()},
                {k: v.clone() for k, v in trainer._reward_net.state_dict().items()}, dict(log.curves), log.metrics,
                {k: buffer._arrays[k].copy() for k in ("obs", "acts", "next_obs")})

    def same(a, b) -> bool:  # generator, discriminator, curves, and the generator transitions it was shown
        return (all(torch.equal(v, b[0][k]) for k, v in a[0].items())
                and all(torch.equal(v, b[1][k]) for k, v in a[1].items()) and a[2] == b[2]
                and all(np.array_equal(v, b[4][k]) for k, v in a[4].items()))

    whole = run("whole", kill_after=None)
    resumed = run("resumed", kill_after=2)
    assert resumed[3]["generator_resumes"] == [[2, True]]
    assert same(resumed, whole), "the resumed run is not the uninterrupted one"
    reset = run("reset", kill_after=2, drop_envs=True)
    assert reset[3]["generator_resumes"] == [[2, False]] and not same(reset, whole)
