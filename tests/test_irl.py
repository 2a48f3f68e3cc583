"""SOLO-IRL and LogReg-IRL on tasks with known answers, the RL reward wrapper, and the noise of App. B.1."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from stable_baselines3.common.env_util import make_vec_env
from toy_tasks import ChainLMDP, far_from_ring, ring, toy_spec

from bench.core.envs import get_spec
from bench.stages.diagnostics import auc, discounted_returns, lift_by_dimension, reward_diagnostics
from bench.stages.reward_env import LearnedRewardVecEnv
from methods import get_method
from methods.base import RunLog, Task
from methods.lmdp import adam
from methods.nets import Bits16Dropout, table4_mlp, without_weight_grads
from methods.solo_irl import Noise, spread_ratio, std_ratio

CPU = torch.device("cpu")


def _fit(name, demos, baseline, spec, seed=0, **cfg):
    method = get_method(name)
    log = RunLog()
    learned = method.fit(Task(spec, demos, baseline, CPU, None), method.config_cls(**cfg), seed, log)
    return learned.reward, log


LOGREG_SMALL = dict(hidden=64, disc_dropout=(0, 0, 0, 0), epochs_stage1=10, epochs_stage2=10, batch_size=512,
                    lr_f=1e-3, lr_r=1e-3, lr_v=1e-3)
SOLO_SMALL = dict(hidden=64, gen_hidden=64, gen_latent=16, disc_dropout=(0, 0, 0, 0), epochs_stage1=8,
                  epochs_stage2=8, batch_size=256, lr_f=1e-3, lr_r=1e-3, lr_v=1e-3, lr_gen=1e-3)


def test_logreg_irl_recovers_the_lmdp_reward():
    """Expert from the optimal control u* (Eq. 7), baseline from p̄: r̃ = r up to a constant (Eq. 16)."""
    mdp = ChainLMDP()
    expert = mdp.sample(mdp.u_star, 200, 30, seed=0)
    baseline = mdp.sample(mdp.p_bar, 200, 30, seed=1)
    reward, log = _fit("logreg-irl", expert, baseline, get_spec("CartPole-v1"), **LOGREG_SMALL)  # spec unused
    states = np.eye(mdp.k, dtype=np.float32)
    assert np.corrcoef(reward.reward(states, None, states), mdp.r)[0, 1] >= 0.9
    losses = [v for _, v in log.curves["stage1_loss_d"]]
    assert np.mean(losses[-5:]) < np.mean(losses[:5])


def _ring_fit(**cfg):
    """SOLO-IRL on the ring's demos, scored on held-out ring states and far-away ones. Each test fits in its own
    body, not in a shared fixture: mutmut orders a mutant's tests by their call time alone, so a fixture's fits
    would run first for every mutant, behind a test that looks instant."""
    demos = ring(50, 60, seed=0)
    reward, log = _fit("solo-irl", demos, None, toy_spec(0.3), **SOLO_SMALL, **cfg)
    return reward, log, ring(10, 60, seed=1).obs, far_from_ring(600, seed=2)


def test_solo_irl_variant_ranks_expert_states_above_far_ones():
    """With the generator's noisy inputs as extra negatives, f + r̃ separates the expert ring (no baseline)."""
    reward, _, held_out, far = _ring_fit(noisy_negatives=True)
    score = lambda x: reward.state_score(x) + reward.reward(x, None, x)  # noqa: E731
    assert auc(score(held_out), score(far)) >= 0.9
    assert auc(reward.state_score(held_out), reward.state_score(far)) >= 0.9


def test_faithful_solo_irl_learns_on_the_ring_and_its_reward_comes_out_inverted():
    """Its losses fall and the fakes approach the expert (stage 2's D on them moves toward 0.5), and yet — a
    finding, kept as a test so a change to it is noticed — the faithful reading's fakes R1(s + ν) are shrunk
    toward the data's centre, so D learns "further out is more real" and r̃ ranks the ring *below* far-away
    states (the planning prototype saw the same on CartPole, AUC 0.18)."""
    reward, log, held_out, far = _ring_fit()
    for key in ("stage1_rec", "stage2_rec"):
        values = [v for _, v in log.curves[key]]
        assert np.mean(values[-5:]) < 0.5 * values[0]
    d_fake = [v for _, v in log.curves["stage2_d_fake"]]
    assert abs(d_fake[-1] - 0.5) < abs(d_fake[0] - 0.5)  # the fakes move toward the 0.5 equilibrium
    assert len(log.metrics["fake_std_over_expert_std_stage1"]) == 2
    assert auc(reward.reward(held_out, None, held_out), reward.reward(far, None, far)) < 0.5


def test_std_ratio_is_undefined_where_the_expert_is_constant():
    expert = torch.stack([torch.arange(8.0), torch.ones(8)], dim=1)  # second dimension never varies
    fake = torch.stack([2 * torch.arange(8.0), torch.arange(8.0)], dim=1)
    ratio = std_ratio(fake, expert)
    assert ratio[0] == pytest.approx(2.0) and ratio[1] is None
    shrunk = expert.mean(0) + 0.5 * (expert - expert.mean(0))
    assert spread_ratio(shrunk, expert) == pytest.approx(0.5) and spread_ratio(expert, expert) == pytest.approx(1.0)


def test_same_seed_same_reward():
    demos = ring(5, 20, seed=0)
    cfg = {**SOLO_SMALL, "epochs_stage1": 1, "epochs_stage2": 1, "steps_per_epoch_stage1": 5,
           "steps_per_epoch_stage2": 5, "disc_dropout": (0, 0.7, 0.7, 0)}
    x = far_from_ring(50, seed=3)
    a, _ = _fit("solo-irl", demos, None, toy_spec(0.3), seed=4, **cfg)
    b, _ = _fit("solo-irl", demos, None, toy_spec(0.3), seed=4, **cfg)
    c, _ = _fit("solo-irl", demos, None, toy_spec(0.3), seed=5, **cfg)
    np.testing.assert_array_equal(a.reward(x, None, x), b.reward(x, None, x))
    assert not np.array_equal(a.reward(x, None, x), c.reward(x, None, x))


def test_noise_follows_appendix_b1():
    spec = get_spec("BipedalWalker-v3")
    noise = Noise(spec.noise, 24, None, CPU, seed=0)  # None: the env spec's σ
    s = torch.zeros(20_000, 24)
    s[:, 8] = 1.0  # one leg on the ground, the other (dim 13) in the air
    out = noise(s)
    assert set(out[:, 8].unique().tolist()) <= {0.0, 1.0} and set(out[:, 13].unique().tolist()) <= {0.0, 1.0}
    assert (out[:, 8] == 0).float().mean().item() == pytest.approx(0.1, abs=0.01)  # ν = -1 with p = 0.1
    assert out[:, 0].std().item() == pytest.approx(0.1, rel=0.05)  # N(0, 0.01): variance 0.01
    assert out[:, 4].std().item() == pytest.approx(0.01, rel=0.05)  # N(0, 0.0001)
    swept = Noise(spec.noise, 24, 0.5, CPU, seed=0)(s)
    assert swept[:, 0].std().item() == pytest.approx(0.5, rel=0.05)


class _FirstCoordinate:
    def reward(self, obs, acts, next_obs):
        return obs[:, 0] * 10 + next_obs[:, 0] + 100 * acts


def test_learned_reward_wrapper_batches_and_uses_the_final_observation():
    venv = LearnedRewardVecEnv(make_vec_env("CartPole-v1", n_envs=3, seed=0), _FirstCoordinate())
    obs = venv.reset()
    for _ in range(200):
        prev = obs.copy()
        obs, rewards, dones, infos = venv.step(np.ones(3, dtype=np.int64))  # push right until it falls
        nxt = np.array([i["terminal_observation"] if d else o for o, d, i in zip(obs, dones, infos, strict=True)])
        np.testing.assert_allclose(rewards, prev[:, 0] * 10 + nxt[:, 0] + 100, rtol=1e-5)
        assert all(i["true_reward"] == 1.0 for i in infos)
        if dones.any():
            break
    assert dones.any()


class _KillAt(RunLog):
    """A RunLog that dies (as a kill would) when a given curve reaches a given step."""

    def __init__(self, key: str, step: int) -> None:
        super().__init__()
        self.key, self.at = key, step

        self.logged: dict[str, list[int]] = {}

    def log(self, step: int, **values: float) -> None:
        if self.key in values and step == self.at:
            raise KeyboardInterrupt
        for k in values:
            self.logged.setdefault(k, []).append(step)
        super().log(step, **values)


def _ring_task(workdir):
    return Task(toy_spec(0.3), ring(5, 20, seed=0), None, CPU, workdir), far_from_ring(50, seed=3)


def _chain_task(workdir):
    mdp = ChainLMDP()
    expert, baseline = mdp.sample(mdp.u_star, 50, 30, seed=0), mdp.sample(mdp.p_bar, 50, 30, seed=1)
    return Task(get_spec("CartPole-v1"), expert, baseline, CPU, workdir), np.eye(mdp.k, dtype=np.float32)


@pytest.mark.parametrize("name, small, task, stage, fast", [
    ("solo-irl", SOLO_SMALL, _ring_task, "stage1", {}),
    ("solo-irl", SOLO_SMALL, _ring_task, "stage2", {}),
    ("solo-irl", SOLO_SMALL, _ring_task, "stage2", {"amp": "bf16", "dropout_masks": "bits16", "fused_adam": True}),
    ("logreg-irl", LOGREG_SMALL, _chain_task, "stage1", {}),
    ("logreg-irl", LOGREG_SMALL, _chain_task, "stage2", {}),
    ("logreg-irl", LOGREG_SMALL, _chain_task, "stage2", {"amp": "bf16", "fused_adam": True}),
])
def test_killed_reward_learning_resumes_to_the_same_reward(tmp_path, name, small, task, stage, fast):
    method = get_method(name)
    cfg = method.config_cls(**{**small, "epochs_stage1": 2, "epochs_stage2": 2, "steps_per_epoch_stage1": 20,
                               "steps_per_epoch_stage2": 20, "disc_dropout": (0, 0.7, 0.7, 0),
                               "checkpoint_every": 10, **fast})

    def fit(workdir, log):
        t, states = task(workdir)
        return method.fit(t, cfg, 7, log).reward, states

    clean_log = RunLog()
    clean, x = fit(tmp_path / "clean", clean_log)
    with pytest.raises(KeyboardInterrupt):
        fit(tmp_path / "killed", _KillAt(f"{stage}_d_true", 30))
    # Say the killed attempt took 1000 s: that must count in the resumed run's cost (no clock is compared).
    (ckpt_file,) = (tmp_path / "killed").glob("*.pt")
    state = torch.load(ckpt_file, weights_only=True)
    torch.save({**state, "wall_s": state["wall_s"] + 1000.0}, ckpt_file)
    resumed_log = _KillAt("none", -1)
    resumed, _ = fit(tmp_path / "killed", resumed_log)
    resumed_log.stop()
    assert resumed_log.wall_s >= 1000.0, "the killed attempt's wall time counts in the cost"
    np.testing.assert_array_equal(clean.reward(x, None, x), resumed.reward(x, None, x))
    assert resumed_log.curves["stage2_loss_d"] == clean_log.curves["stage2_loss_d"]
    # It continued from the checkpoint (step 30 of the killed stage), it did not start again.
    first = {k: steps[0] for k, steps in resumed_log.logged.items()}
    assert first[f"{stage}_d_true"] == 30 and ("stage1_d_true" not in first if stage == "stage2" else True)


def test_bits16_dropout_is_dropout():
    torch.manual_seed(0)
    drop = Bits16Dropout(0.7)
    x = torch.ones(512, 1023, requires_grad=True)  # an odd size: the last 64-bit draw is only partly used
    y = drop(x)
    dropped = (y == 0).float().mean().item()
    assert abs(dropped - 0.7) < 0.005
    assert torch.allclose(y[y != 0], torch.tensor(1 / 0.3))  # kept units scaled like nn.Dropout
    assert abs(y.mean().item() - 1.0) < 0.02  # expectation preserved
    y.sum().backward()
    torch.testing.assert_close(x.grad, y.detach())  # gradient = mask / (1 - p)
    assert not torch.equal(drop(x), drop(x))  # a fresh mask each call
    assert torch.equal(drop.eval()(x), x)
    with pytest.raises(ValueError):
        Bits16Dropout(1.0)


def test_bits16_dropout_gives_the_numbers_of_its_first_version_in_bf16_and_fp32():
    """The mask is read through uint8 for speed; the numbers must stay those of the bool version (the runs made
    with it stay reproducible)."""
    for dtype in (torch.bfloat16, torch.float32):
        x = torch.randn(64, 1023).to(dtype)
        torch.manual_seed(1)
        y = Bits16Dropout(0.7)(x)
        torch.manual_seed(1)
        bits = torch.empty((x.numel() + 3) // 4, dtype=torch.int64).random_(-(2**63), 2**63 - 1)
        keep = bits.view(torch.int16)[: x.numel()].view(x.shape) >= round(0.7 * 2**16) - 2**15
        assert torch.equal(y, x * (keep.to(dtype) * (1.0 / 0.3)))


def test_a_generator_step_through_its_discriminator_skips_only_the_discriminators_weight_gradients():
    torch.manual_seed(0)
    disc, other = table4_mlp(4, 1, 16), table4_mlp(4, 1, 16)
    other[0].weight.requires_grad_(False)  # frozen before: must stay frozen after
    x = torch.randn(8, 4, requires_grad=True)
    disc(x).sum().backward()
    plain_input_grad = x.grad.clone()
    disc.zero_grad(set_to_none=True)
    x.grad = None
    with without_weight_grads(disc, other):
        out = disc(x).sum() + other(x).sum()
    out.backward()
    assert all(p.grad is None for p in [*disc.parameters(), *other.parameters()])
    torch.testing.assert_close(x.grad - torch.autograd.grad(other(x).sum(), x)[0], plain_input_grad)
    assert all(p.requires_grad for p in disc.parameters())
    assert not other[0].weight.requires_grad and other[0].bias.requires_grad


class _DistanceReward:
    """A reward that is ±(distance from the ring's centre), for the diagnostic below."""

    def __init__(self, sign: float) -> None:
        self.sign = sign

    def reward(self, obs, acts, next_obs):
        return self.sign * np.linalg.norm(obs, axis=1)


def test_distance_diagnostic_tells_a_novelty_reward_from_a_one_class_one():
    train, held_out = ring(5, 20, seed=0), ring(5, 20, seed=1)
    far = far_from_ring(200, seed=2)
    random = dataclasses.replace(held_out, obs=far, next_obs=far)
    novelty = reward_diagnostics(_DistanceReward(+1.0), held_out, random, train=train)
    one_class = reward_diagnostics(_DistanceReward(-1.0), held_out, random, train=train)
    assert novelty["spearman_reward_distance"] > 0.5 and novelty["auc_reward_expert_vs_random"] < 0.5
    assert one_class["spearman_reward_distance"] < -0.5 and one_class["auc_reward_expert_vs_random"] > 0.5


class _FirstDimReward:
    """A reward that is −|s[0]|: expert-like only in dimension 0."""

    def reward(self, obs, acts, next_obs):
        return -np.abs(obs[:, 0])


def test_dimension_lift_names_the_dimension_that_makes_random_states_score_high():
    held_out = ring(5, 20, seed=1)  # 2-D ring of radius 1 around the origin
    far = far_from_ring(200, seed=2)
    random = dataclasses.replace(held_out, obs=far, next_obs=far)
    lifts = lift_by_dimension(_FirstDimReward().reward, held_out, random)
    assert lifts[0] < -0.5 and lifts[1] == 0.0  # far states' s[0] lowers the reward; s[1] does not matter
    flipped = lift_by_dimension(lambda o, a, n: -_FirstDimReward().reward(o, a, n), held_out, random)
    assert flipped[0] == -lifts[0]
    d = reward_diagnostics(_FirstDimReward(), held_out, random)
    assert d["reward_lift_by_dim"] == lifts and d["reward_std_expert_and_random"] > 0
    # each held-out state takes its own random state's value: half the random states have s[0] = 0, half 10, so
    # r = s[0] lifts by 5 − mean(expert s[0]) on average over 100 draws (sd 0.5), 0 or 10 if one draw served all
    halves = far.copy()
    halves[:, 0] = np.where(np.arange(len(far)) % 2 == 0, 0.0, 10.0)
    mixed = dataclasses.replace(held_out, obs=halves, next_obs=halves)
    lift = lift_by_dimension(lambda o, a, n: o[:, 0], held_out, mixed)[0]
    assert lift == pytest.approx(5.0 - held_out.obs[:, 0].mean(), abs=2.0)


class _TransitionReward:
    """r(s, a, s′) = (s[0] + a + 2·s′[1])^power: a reward that reads every argument it is handed."""

    def __init__(self, power: int = 1) -> None:
        self.power = power

    def reward(self, obs, acts, next_obs):
        return (obs[:, 0] + acts + 2 * next_obs[:, 1]) ** self.power


class _WithStateScore(_TransitionReward):
    """The same reward with SOLO-IRL's f beside it: f(s) = −| |s| − 1 |, highest on the unit ring."""

    def state_score(self, obs):
        return -np.abs(np.linalg.norm(obs, axis=1) - 1)


def _with_true_reward(demos, seed: int):
    """`demos` with actions in {0, 1, 2} and the true reward set to `_TransitionReward`'s, so a learned reward
    equal to it correlates at exactly 1."""
    acts = np.random.default_rng(seed).integers(0, 3, len(demos.obs))
    return dataclasses.replace(demos, acts=acts, rewards=_TransitionReward().reward(demos.obs, acts, demos.next_obs))


def test_reward_diagnostics_correlate_the_whole_transition_with_the_true_reward_and_score_f_apart():
    """Pearson and Spearman over expert, random and noisy-expert transitions: 1 and 1 for the true reward, a monotone
    copy keeps Spearman at 1 and lowers Pearson, and a noisy set whose true reward disagrees lowers both (it is
    counted). f (where the model has one) gets its own AUC, spread and lifts. A constant reward has nothing to
    correlate. Fails if a transition's action or next state is not handed to the reward, if the noisy set or f's
    numbers are dropped, or if a constant reward's NaN correlations are recorded."""
    held_out = _with_true_reward(ring(5, 20, seed=1), 3)
    far = far_from_ring(100, seed=2)
    random = _with_true_reward(dataclasses.replace(held_out, obs=far, next_obs=far[::-1]), 4)
    exact = reward_diagnostics(_TransitionReward(), held_out, random)
    assert exact["pearson_true_reward"] == pytest.approx(1.0) and exact["spearman_true_reward"] == pytest.approx(1.0)
    cubed = reward_diagnostics(_TransitionReward(3), held_out, random)
    assert cubed["spearman_true_reward"] == pytest.approx(1.0) and cubed["pearson_true_reward"] < 0.99
    against = dataclasses.replace(held_out, rewards=-held_out.rewards)
    counted = reward_diagnostics(_TransitionReward(), held_out, random, noisy=against)
    assert counted["pearson_true_reward"] < 0.9 and counted["spearman_true_reward"] < 0.9

    model = _WithStateScore()
    d = reward_diagnostics(model, held_out, random)
    e_f, b_f = model.state_score(held_out.obs), model.state_score(random.obs)
    assert d["auc_f_expert_vs_random"] == auc(e_f, b_f) == 1.0  # far states lie 0.5 off the ring or more
    assert d["f_std_expert_and_random"] == pytest.approx(float(np.std(np.r_[e_f, b_f])))
    assert d["f_lift_by_dim"] == lift_by_dimension(lambda o, a, n: model.state_score(o), held_out, random)
    assert "auc_f_expert_vs_random" not in exact  # no f, no f numbers

    class Constant:
        def reward(self, obs, acts, next_obs):
            return np.zeros(len(obs))

    flat = reward_diagnostics(Constant(), held_out, random, train=held_out)
    assert not {"pearson_true_reward", "spearman_true_reward", "spearman_reward_distance"} & set(flat)


def test_solo_irl_norm_standardises_what_every_discriminator_sees():
    demos = ring(5, 20, seed=0)
    scale = np.array([1.0, 0.01, 0.0], dtype=np.float32)  # a squashed ring (dims 100× apart in std), and a
    demos = dataclasses.replace(  # third dimension the expert never varies
        demos, obs=np.c_[demos.obs, demos.obs[:, :1]] * scale, next_obs=np.c_[demos.next_obs, demos.obs[:, :1]] * scale
    )
    cfg = {**SOLO_SMALL, "epochs_stage1": 1, "epochs_stage2": 1, "steps_per_epoch_stage1": 2,
           "steps_per_epoch_stage2": 2}
    method = get_method("solo-irl-norm")
    assert method.config_cls().normalize_obs and not get_method("solo-irl").config_cls().normalize_obs
    reward = method.fit(Task(toy_spec(0.3), demos, None, CPU, None), method.config_cls(**cfg), 0, RunLog()).reward
    states = np.concatenate([demos.obs, demos.next_obs])
    for net in (reward.f, reward.r, reward.v):
        standardise, inner = net[0], net[1]
        np.testing.assert_allclose(standardise.mean.numpy(), states.mean(0), rtol=1e-5, atol=1e-7)
        std = np.r_[states.std(0)[:2] + 1e-6, 1.0]  # the constant dimension is only centred
        np.testing.assert_allclose(standardise.std.numpy(), std, rtol=1e-5)
        x = torch.as_tensor(np.c_[far_from_ring(20, seed=3), np.ones(20, dtype=np.float32)])
        with torch.no_grad():
            scaled = inner((x - torch.as_tensor(states.mean(0))) / torch.as_tensor(std, dtype=torch.float32))
            torch.testing.assert_close(net(x), scaled, rtol=1e-4, atol=1e-5)


def test_discounted_returns_restart_the_discount_at_every_episode():
    demos = ring(3, 20, seed=0)
    demos = dataclasses.replace(demos, episode_lengths=np.array([5, 15, 40]))
    got = discounted_returns(np.ones(len(demos)), demos, gamma=0.9)
    np.testing.assert_allclose(got, [(1 - 0.9**n) / (1 - 0.9) for n in (5, 15, 40)])


def test_discounted_return_diagnostic_sees_what_the_state_auc_does_not():
    """A reward that grows away from the ring ranks far states first (AUC < 0.5), yet pays a 20-step expert
    episode more than a 5-step far one: RL with termination kept would be pushed to survive, not to leave."""
    held_out = ring(5, 20, seed=1)
    far = far_from_ring(200, seed=2)
    random = dataclasses.replace(held_out, obs=far, next_obs=far, episode_lengths=np.full(40, 5))
    d = reward_diagnostics(_DistanceReward(+1.0), held_out, random, gamma=0.99)
    assert d["auc_reward_expert_vs_random"] < 0.5
    assert d["discounted_return_expert"] > d["discounted_return_random"] > 0 and d["gamma"] == 0.99
    flipped = reward_diagnostics(_DistanceReward(-1.0), held_out, random, gamma=0.99)
    assert flipped["auc_reward_expert_vs_random"] > 0.5
    assert flipped["discounted_return_expert"] < flipped["discounted_return_random"] < 0  # dying early pays
    assert "discounted_return_expert" not in reward_diagnostics(_DistanceReward(+1.0), held_out, random)


def test_fused_adam_is_the_fused_kernel_and_off_by_default():
    net = table4_mlp(3, 1, 8)
    cfg = get_method("solo-irl").config_cls
    assert adam(net.parameters(), cfg(fused_adam=True), lr=1e-3).param_groups[0]["fused"] is True
    assert not adam(net.parameters(), cfg(), lr=1e-3).param_groups[0]["fused"]
