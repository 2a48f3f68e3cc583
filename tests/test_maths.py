"""Known answers for the maths: each loss of Eqs. (15), (18), (22)–(25) and D2's logit (Eqs. 16–17) against a
value computed by hand on a tiny batch, with every term made to matter (a swapped or dropped term fails); what
each network of SOLO-IRL's stage loops is trained on; LogReg-IRL's batching and Eq. (11)'s correction."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn
from toy_tasks import ChainLMDP, far_from_ring, ring, toy_spec

from methods import get_method
from methods.base import RunLog, Task, load_reward
from methods.lmdp import StateReward, d2_logit
from methods.logreg_irl import _CorrectedStateReward, _LabelledSampler, cross_entropy
from methods.solo_irl import lsgan_d_loss, lsgan_g_loss, reconstruction

CPU = torch.device("cpu")
T = torch.tensor


def _linear(weights: list[float], bias: float) -> nn.Module:
    """s ↦ w·s + b, a network with a known output."""
    net = nn.Linear(len(weights), 1)
    with torch.no_grad():
        net.weight.copy_(T([weights]))
        net.bias.fill_(bias)
    return net


# ---- Eqs. (22)–(25): SOLO-IRL's losses ------------------------------------------------------------------------


def test_eq22_discriminator_loss():
    # ½E[(D(x) − 1)²] + ½E[D(x̃)²] = ½·(0.25 + 0.01)/2 + ½·(0.04 + 0.16)/2 = 0.065 + 0.05
    assert lsgan_d_loss(T([0.5, 0.9]), T([0.2, 0.4])).item() == pytest.approx(0.115)
    # the two classes are not interchangeable: swapped, the loss is ½·(0.64 + 0.36)/2 + ½·(0.25 + 0.81)/2
    assert lsgan_d_loss(T([0.2, 0.4]), T([0.5, 0.9])).item() == pytest.approx(0.515)


def test_eq23_generator_loss_pulls_fakes_toward_real():
    # ½E[(D(x̃) − 1)²] = ½·(0.64 + 0.36)/2; the inverted objective ½E[D(x̃)²] would give 0.05
    assert lsgan_g_loss(T([0.2, 0.4])).item() == pytest.approx(0.25)
    d = T([0.2, 0.4], requires_grad=True)
    lsgan_g_loss(d).backward()
    assert (d.grad < 0).all()  # descending it raises D on the fakes


def test_eq24_reconstruction_norm_per_sample():
    target, fake = T([[0.0, 0.0], [1.0, 1.0]]), T([[3.0, 4.0], [1.0, 1.0]])
    assert reconstruction(target, fake, "l2").item() == pytest.approx(2.5, abs=1e-5)  # mean(‖(3, 4)‖, 0)
    assert reconstruction(target, fake, "squared").item() == pytest.approx(12.5)  # mean(25, 0)


def test_eq25_and_eq22_make_each_term_matter_in_a_generator_step():
    """The stage-2 generator loss is L_adv + L_rec(s) + L_rec(s'): zeroing any one term changes it."""
    d = T([0.3])
    s, s_fake, s2, s2_fake = T([[0.0, 0.0]]), T([[3.0, 4.0]]), T([[1.0, 1.0]]), T([[1.0, 2.0]])
    total = lsgan_g_loss(d) + reconstruction(s, s_fake, "l2") + reconstruction(s2, s2_fake, "l2")
    assert total.item() == pytest.approx(0.5 * 0.49 + 5.0 + 1.0, abs=1e-5)


# ---- Eqs. (16)–(17): the LMDP discriminator ----------------------------------------------------------------------


def test_eq16_d2_logit_with_distinct_f_r_v():
    f, r, v = _linear([1.0, 0.0], 0.5), _linear([0.0, 2.0], -1.0), _linear([3.0, 1.0], 0.25)
    s, s_next, gamma = T([[1.0, 2.0]]), T([[3.0, 5.0]]), 0.9
    # f(s) = 1.5, r̃(s) = 3, Ṽ(s) = 5.25, Ṽ(s') = 14.25: 1.5 + 3 + 0.9·14.25 − 5.25 = 12.075
    assert d2_logit(f, r, v, s, s_next, gamma).item() == pytest.approx(12.075, abs=1e-5)
    # a swapped shaping term, γṼ(s) − Ṽ(s'), gives 1.5 + 3 + 4.725 − 14.25 = −5.025; a dropped one gives 4.5
    assert d2_logit(f, r, v, s, s_next, 0.0).item() == pytest.approx(1.5 + 3.0 - 5.25, abs=1e-5)


def test_state_reward_sources_on_known_networks():
    f, r, v = _linear([1.0, 0.0], 0.5), _linear([0.0, 2.0], -1.0), _linear([3.0, 1.0], 0.25)
    reward = StateReward(f, r, v, 0.9, CPU)
    s, s_next = np.array([[1.0, 2.0]]), np.array([[3.0, 5.0]])
    assert reward.reward(s, None, s_next) == pytest.approx([3.0])  # r̃(s_t) alone: the paper's RL reward
    assert reward.shaped(s, None, s_next) == pytest.approx([3.0 + 0.9 * 14.25 - 5.25])
    assert reward.state_score(s) == pytest.approx([1.5])
    from bench.stages.reward_env import learned_reward

    assert learned_reward(reward, "logit", s, None, s_next) == pytest.approx([12.075])  # solo-irl-neg's reward
    assert learned_reward(reward, "shaped", s, None, s_next) == pytest.approx([10.575])
    corrected = _CorrectedStateReward(f, r, v, 0.9, CPU, correction=math.log(3))
    assert corrected.state_score(s) == pytest.approx([1.5 + math.log(3)])  # Eq. (11)
    assert corrected.reward(s, None, s_next) == pytest.approx([3.0])  # r̃ is unaffected


# ---- Eqs. (15), (18), (11): LogReg-IRL ---------------------------------------------------------------------------


def test_eq15_cross_entropy_balanced_and_pooled():
    logit, label = T([0.0, math.log(3)]), T([1.0, 0.0])
    # −log σ(0) = log 2 for the expert; −log(1 − σ(log 3)) = log 4 for the baseline
    assert cross_entropy(logit, label, "balanced").item() == pytest.approx(math.log(2) + math.log(4))
    assert cross_entropy(logit, label, "pooled").item() == pytest.approx((math.log(2) + math.log(4)) / 2)
    # balanced weighs each class by its own mean, whatever their counts
    logit3, label3 = T([0.0, 0.0, math.log(3)]), T([1.0, 1.0, 0.0])
    assert cross_entropy(logit3, label3, "balanced").item() == pytest.approx(math.log(2) + math.log(4))
    assert cross_entropy(logit3, label3, "pooled").item() == pytest.approx((2 * math.log(2) + math.log(4)) / 3)


class _Demos:
    def __init__(self, n: int, value: float) -> None:
        self.obs = np.full((n, 1), value, dtype=np.float32)
        self.next_obs = self.obs + 1


def test_pooled_batches_draw_classes_by_their_counts_and_eq11_corrects_for_it():
    expert, baseline = _Demos(100, 1.0), _Demos(300, -1.0)
    pooled = _LabelledSampler(expert, baseline, "pooled", CPU, seed=0)
    assert pooled.log_ratio_correction == pytest.approx(math.log(3))
    labels = torch.cat([pooled.sample(256)[2] for _ in range(20)])
    assert len(labels) == 20 * 512 and labels.mean().item() == pytest.approx(0.25, abs=0.02)
    s, s_next, label = pooled.sample(256)
    assert torch.equal(s[label == 1], torch.ones_like(s[label == 1]))  # labels follow the samples' class
    assert torch.equal(s_next[label == 0], torch.zeros_like(s_next[label == 0]))
    balanced = _LabelledSampler(expert, baseline, "balanced", CPU, seed=0)
    assert balanced.log_ratio_correction == 0.0
    assert balanced.sample(64)[2].tolist() == [1.0] * 64 + [0.0] * 64


def _calls(monkeypatch, module, name: str) -> list[tuple[tuple, dict]]:
    """Every call of `module.<name>` while the test runs, as (args, kwargs); the real function still runs."""
    calls, real = [], getattr(module, name)

    def spy(*args, **kwargs):
        calls.append((args, kwargs))
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, spy)
    return calls


# ---- SOLO-IRL's stage loops: which parameters move under which loss ---------------------------------------------


def _solo(monkeypatch, record_steps: dict, **cfg):
    """Fit SOLO-IRL on a tiny ring, with every optimiser step recorded by the parameters it changed."""
    import methods.solo_irl as solo

    real_descend = solo.descend

    def spy(opt, loss):
        before = [p.detach().clone() for g in opt.param_groups for p in g["params"]]
        real_descend(opt, loss)
        after = [p.detach() for g in opt.param_groups for p in g["params"]]
        moved = sum(not torch.equal(a, b) for a, b in zip(before, after, strict=True))
        record_steps.setdefault(id(opt), []).append(moved)

    monkeypatch.setattr(solo, "descend", spy)
    small = dict(hidden=16, gen_hidden=16, gen_latent=4, disc_dropout=(0, 0, 0, 0), epochs_stage1=1,
                 steps_per_epoch_stage1=30, epochs_stage2=1, steps_per_epoch_stage2=30, batch_size=64, lr_f=1e-3,
                 lr_r=1e-3, lr_v=1e-3, lr_gen=1e-3)
    method = get_method("solo-irl")
    log = RunLog()
    learned = method.fit(Task(toy_spec(0.3), ring(3, 20, seed=0), None, CPU, None),
                         method.config_cls(**{**small, **cfg}), 0, log)
    return learned.reward, log


def test_stage_one_generator_step_raises_d_on_its_fakes_and_leaves_f_alone(monkeypatch):
    """Eq. (23) without the reconstruction term and with f's learning rate 0: only R1 learns, and it learns to
    fool D1 — D on the fakes rises. The same fit with the objective inverted (½E[D(x̃)²]) makes it fall."""
    import methods.solo_irl as solo

    def d_fake_change(**cfg) -> float:
        steps: dict = {}
        _, log = _solo(monkeypatch, steps, rec_weight=0.0, lr_f=0.0, lr_gen=1e-2, steps_per_epoch_stage1=100, **cfg)
        f_steps, r1_steps = list(steps.values())[:2]
        assert set(f_steps) == {0}  # lr 0: f never moves
        assert all(m > 0 for m in r1_steps)
        d_fake = [v for _, v in log.curves["stage1_d_fake"]]
        return d_fake[-1] - d_fake[0]

    assert d_fake_change() > 0.01
    monkeypatch.setattr(solo, "lsgan_g_loss", lambda d: 0.5 * (d**2).mean())
    assert d_fake_change() < 0


def test_each_stage_trains_only_its_own_networks(monkeypatch):
    steps: dict = {}
    reward, _ = _solo(monkeypatch, steps)
    opt_f, opt_r1, opt_d2, opt_g2 = steps.values()
    assert len(opt_f) == len(opt_r1) == len(opt_d2) == len(opt_g2) == 30
    assert all(m > 0 for m in opt_f + opt_r1 + opt_d2 + opt_g2)  # every step moves its own parameters
    # f is frozen in stage 2: its weights are what stage 1 left (checked through the returned reward's f)
    assert not any(p.requires_grad for p in reward.f.parameters())


def test_both_stages_log_every_log_every_steps_and_their_last_step(monkeypatch):
    """The curves Figs 6–7 draw: a point at step 0, every `log_every` steps and at each stage's last step."""
    _, log = _solo(monkeypatch, {}, log_every=7)
    for name in ("stage1_d_true", "stage1_loss_g", "stage2_d_fake", "stage2_rec"):
        assert [step for step, _ in log.curves[name]] == [0, 7, 14, 21, 28, 29], name
    logreg_log = RunLog()
    _logreg(monkeypatch, [], log_every=3, run_log=logreg_log)
    stage_curves = {name: [step for step, _ in points] for name, points in logreg_log.curves.items()}
    assert stage_curves and all(steps == [0, 3, 4] for steps in stage_curves.values()), stage_curves


def test_the_init_option_reaches_all_three_generators(monkeypatch):
    """`init = "lecun_normal"` (the Chainer-style ablation) builds R1, R2 and R3 with it, not only the discriminators."""
    import methods.solo_irl as solo

    calls = _calls(monkeypatch, solo, "encoder_decoder")
    _solo(monkeypatch, {}, init="lecun_normal", steps_per_epoch_stage1=1, steps_per_epoch_stage2=1)
    assert [args[4] if len(args) > 4 else kwargs.get("init") for args, kwargs in calls] == ["lecun_normal"] * 3


def test_the_rec_norm_option_reaches_every_reconstruction_term_of_both_stages(monkeypatch):
    """`rec_norm = "squared"` reaches Eq. (24)'s term in stage 1 and both of Eq. (25)'s in stage 2 (the default "l2"
    would hide a term that dropped the option: mutmut's fit_189 survived)."""
    import methods.solo_irl as solo

    calls = _calls(monkeypatch, solo, "reconstruction")
    _solo(monkeypatch, {}, rec_norm="squared", steps_per_epoch_stage1=1, steps_per_epoch_stage2=1)
    norms = [args[2] if len(args) > 2 else kwargs.get("norm") for args, kwargs in calls]
    assert norms == ["squared"] * 3  # one stage-1 step (Eq. 24), then Eq. (25)'s two terms in one stage-2 step


def test_each_learning_rate_reaches_its_own_optimiser(monkeypatch):
    """lr 0 for one network group freezes exactly that group (Table 4's rates are per network): f's in stage 1,
    the generators' in both stages (R1; R2 and R3), nothing else. Optimisers in the order they first step:
    stage 1's D and G, stage 2's D2 and G2."""
    for frozen, still in (("lr_f", {0}), ("lr_gen", {1, 3})):
        steps: dict = {}
        _solo(monkeypatch, steps, **{frozen: 0.0})
        moved = list(steps.values())
        assert len(moved) == 4
        for i, counts in enumerate(moved):
            assert (set(counts) == {0}) == (i in still), f"{frozen} = 0: optimiser {i} moved {counts}"


def test_frozen_f_does_not_change_during_stage_two(monkeypatch):
    import methods.solo_irl as solo

    snapshots = []
    real = solo.cast_once

    def after_stage1(f):
        snapshots.append({k: v.clone() for k, v in f.state_dict().items()})
        return real(f)

    monkeypatch.setattr(solo, "cast_once", after_stage1)
    reward, _ = _solo(monkeypatch, {}, amp="bf16")  # cast_once is called where stage 2 starts
    assert snapshots and all(torch.equal(v, reward.f.state_dict()[k]) for k, v in snapshots[0].items())


# ---- a reward's networks outside the fit: eval-mode forwards from a checkpoint, value, save/load -----------------


def _nets(slope: float) -> dict[str, nn.Module]:
    from methods.lmdp import scalar_net
    from methods.solo_irl import _Standardise

    torch.manual_seed(0)
    f = nn.Sequential(_Standardise(np.array([0.5, -1.0, 2.0]), np.array([2.0, 0.5, 4.0])),
                      scalar_net(3, 8, (0.3, 0.3, 0.3, 0.3), slope=slope))  # normalize_obs puts the standardisation first
    return {"f": f.eval(), "r": scalar_net(3, 8, (0.3, 0.3, 0.3, 0.3), slope=slope).eval(),
            "v": scalar_net(3, 16, (0.3, 0.3, 0.3, 0.3), slope=slope).eval()}


@pytest.mark.parametrize("slope", [0.01, 0.2])
def test_eval_forward_rebuilds_a_networks_eval_mode_output_from_its_state_dict_alone(slope):
    from methods.lmdp import eval_forward

    x = torch.randn(64, 3, generator=torch.Generator().manual_seed(1)) * 3
    for name, net in _nets(slope).items():
        with torch.no_grad():
            expected = net(x).squeeze(-1)
        got = eval_forward(net.state_dict(), slope)(x)
        assert got.shape == (64,), name
        torch.testing.assert_close(got, expected, msg=name)
    # the slope matters (negative pre-activations exist), so a forward rebuilt with another one differs
    net = _nets(slope)["r"]
    assert not torch.allclose(eval_forward(net.state_dict(), 0.5)(x), net(x).squeeze(-1))


def test_a_checkpoint_file_tells_its_progress_and_gives_its_networks(tmp_path):
    from methods.lmdp import Checkpoint

    nets = _nets(0.2)
    log = RunLog()
    path = tmp_path / "fit.pt"
    ckpt = Checkpoint(path, every=10, generators={"g": torch.Generator().manual_seed(0)}, leaky_slope=0.2)
    totals = {"stage1": 30, "stage2": 50}
    ckpt.step("stage1", 7, totals, {"f": nets["f"]}, log)  # not a multiple of `every`: nothing written
    assert not path.exists()
    ckpt.step("stage1", 30, totals, {"f": nets["f"]}, log)  # a stage's last step always is
    assert Checkpoint.progress(path)[:3] == ("stage1", 30, 80)
    assert set(Checkpoint.networks(path)) == {"f"}  # r̃ and Ṽ exist from stage 2 on
    ckpt.step("stage2", 20, totals, nets, log)
    stage, done, total, wall = Checkpoint.progress(path)
    assert (stage, done, total) == ("stage2", 50, 80) and wall is not None and wall >= 0  # 30 of stage 1 + 20
    x = torch.randn(16, 3, generator=torch.Generator().manual_seed(2))
    forwards = Checkpoint.networks(path)
    assert set(forwards) == {"f", "r", "v"}
    for name, net in nets.items():
        with torch.no_grad():
            torch.testing.assert_close(forwards[name](x), net(x).squeeze(-1), msg=name)  # with the saved slope


def test_a_saved_reward_loads_as_the_same_reward_value_and_state_score(tmp_path):
    nets = _nets(0.01)
    reward = StateReward(nets["f"], nets["r"], nets["v"], 0.9, CPU)
    obs = np.random.default_rng(0).normal(size=(32, 3)) * 2
    with torch.no_grad():
        v = nets["v"](torch.as_tensor(obs, dtype=torch.float32)).squeeze(-1).double().numpy()
    np.testing.assert_allclose(reward.value(obs), v, rtol=1e-6)  # Ṽ, not r̃ or f
    assert not np.allclose(reward.value(obs), reward.reward(obs, None, obs))
    reward.save(tmp_path / "reward.pt")
    back = load_reward(tmp_path / "reward.pt")
    assert back.gamma == 0.9 and back.device == CPU
    for name in ("value", "state_score"):
        np.testing.assert_array_equal(getattr(back, name)(obs), getattr(reward, name)(obs))
    np.testing.assert_array_equal(back.shaped(obs, None, obs[::-1]), reward.shaped(obs, None, obs[::-1]))
    reward.save(tmp_path / "half.pt", half=True)
    half = load_reward(tmp_path / "half.pt")
    assert all(p.dtype == torch.float32 for net in (half.f, half.r, half.v) for p in net.parameters())
    np.testing.assert_allclose(half.value(obs), reward.value(obs), atol=2e-2 * np.ptp(reward.value(obs)))


def test_cast_once_gives_the_values_autocast_would_and_leaves_the_frozen_network_as_it_was():
    from methods.lmdp import cast_once

    f = _nets(0.01)["f"]
    copy = cast_once(f)
    linears = [m for m in copy.modules() if isinstance(m, nn.Linear)]
    assert linears and all(m.weight.dtype == torch.bfloat16 for m in linears)
    assert all(p.dtype == torch.float32 for p in f.parameters())  # a copy: f itself is untouched
    x = torch.randn(8, 3, generator=torch.Generator().manual_seed(4))
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        torch.testing.assert_close(copy(x), f(x))  # the same bf16 numbers autocast makes from f


class _NotAWeight:
    """An arbitrary pickled object: what a checkpoint file of unknown origin could smuggle in."""


def test_checkpoint_files_are_read_as_weights_only_and_older_ones_get_the_default_slope(tmp_path):
    import pickle

    from methods.lmdp import LEAKY_SLOPE, Checkpoint

    nets = _nets(LEAKY_SLOPE)
    state = {"stage": "stage2", "step": 5, "totals": {"stage1": 10, "stage2": 10},
             "modules": {k: m.state_dict() for k, m in nets.items()}}  # written before `leaky_slope` was kept
    torch.save(state, tmp_path / "old.pt")
    x = torch.randn(8, 3, generator=torch.Generator().manual_seed(5))
    with torch.no_grad():
        torch.testing.assert_close(Checkpoint.networks(tmp_path / "old.pt")["r"](x), nets["r"](x).squeeze(-1))
    torch.save({**state, "smuggled": _NotAWeight()}, tmp_path / "odd.pt")
    for read in (Checkpoint.progress, Checkpoint.networks):
        with pytest.raises(pickle.UnpicklingError):
            read(tmp_path / "odd.pt")  # `bench status --diagnose` never unpickles code from a file


def test_expert_minibatches_follow_their_own_seed_pair_s_with_its_successor_and_are_float32():
    from methods.lmdp import ExpertSampler

    obs = np.arange(40, dtype=np.float64).reshape(20, 2)  # float64 in: what a user's demonstrations may hold
    next_obs = obs + 0.5
    torch.manual_seed(0)
    s, s_next = ExpertSampler(obs, next_obs, CPU, seed=3).sample(64)
    torch.manual_seed(123)  # the global RNG (dropout's) does not decide which transitions a step sees
    s2, _ = ExpertSampler(obs, next_obs, CPU, seed=3).sample(64)
    assert torch.equal(s, s2) and s.dtype == s_next.dtype == torch.float32
    torch.testing.assert_close(s_next, s + 0.5)  # each s_t with its own s_{t+1}
    assert len({tuple(row.tolist()) for row in s}) > 10  # a uniform draw over the 20, not one transition
    s3, _ = ExpertSampler(obs, next_obs, CPU, seed=4).sample(64)
    assert not torch.equal(s, s3)


def test_generator_is_table_4s_encoder_decoder_with_leaky_relu_after_every_layer_but_the_last():
    """R (Table 4): Linear n→h→h→latent, then latent→h→h→n, a leaky ReLU after each Linear except the output one;
    `init` reaches every layer."""
    from methods.solo_irl import encoder_decoder

    torch.manual_seed(0)
    net = encoder_decoder(3, 8, 2, slope=0.3)
    linears = [m for m in net if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(3, 8), (8, 8), (8, 2), (2, 8), (8, 8), (8, 3)]
    assert [type(m) for m in net] == [nn.Linear, nn.LeakyReLU] * 5 + [nn.Linear]
    x = 3 * torch.randn(200, 3)  # enough inputs that every layer sees negative pre-activations (5 did not, at the latent)
    expected = x
    for i, layer in enumerate(linears):
        expected = layer(expected)
        if i < len(linears) - 1:
            expected = nn.functional.leaky_relu(expected, 0.3)
    torch.testing.assert_close(net(x), expected)
    lecun = encoder_decoder(3, 256, 64, init="lecun_normal")
    for m in lecun:
        if isinstance(m, nn.Linear):
            assert torch.count_nonzero(m.bias) == 0
            assert abs(m.weight.std().item() * m.in_features**0.5 - 1) < 0.15


def _tiny_solo_fit(spec, **cfg) -> RunLog:
    method = get_method("solo-irl")
    tiny = dict(hidden=8, gen_hidden=8, gen_latent=2, disc_dropout=(0, 0, 0, 0), epochs_stage1=1,
                steps_per_epoch_stage1=4, epochs_stage2=1, steps_per_epoch_stage2=4, batch_size=16)
    log = RunLog()
    method.fit(Task(spec, ring(2, 10, seed=0), None, CPU, None), method.config_cls(**{**tiny, **cfg}), 0, log)
    return log


def test_solo_irl_takes_a_noise_spec_with_one_entry_per_dimension_and_names_the_env_of_one_that_does_not():
    """Paper Table 5 gives ν per state dimension (BipedalWalker); a spec of another length is refused, by env."""
    import dataclasses

    from bench.core.envs import NoiseSpec, NormalNoise
    from bench.core.errors import BenchError

    def fit(*dims):
        return _tiny_solo_fit(dataclasses.replace(toy_spec(0.3), noise=NoiseSpec(tuple(NormalNoise(v) for v in dims))))

    np.testing.assert_allclose(fit(0.01, 0.04).metrics["noise_std"], [0.1, 0.2], rtol=1e-6)
    with pytest.raises(BenchError, match="noise spec for Pendulum-v1 has 3 dims, the env has 2"):
        fit(0.01, 0.04, 0.09)


def test_solo_irl_noise_std_replaces_the_specs_sigma_in_every_dimension():
    """The Fig. 8 sweep's knob: σ for all dimensions instead of the env spec's."""
    np.testing.assert_allclose(_tiny_solo_fit(toy_spec(0.3)).metrics["noise_std"], [0.3, 0.3], rtol=1e-6)
    np.testing.assert_allclose(_tiny_solo_fit(toy_spec(0.3), noise_std=0.5).metrics["noise_std"], [0.5, 0.5])


def test_solo_irl_d_on_logits_is_an_option_that_changes_what_d_outputs():
    """`d_is_probability` (default, the paper's D = σ(logit) in Eqs. 22–23) against D on raw logits."""
    prob = _tiny_solo_fit(toy_spec(0.3)).curves
    logit = _tiny_solo_fit(toy_spec(0.3), d_is_probability=False).curves
    values = [v for name in ("stage1_d_true", "stage1_d_fake") for _, v in prob[name]]
    assert all(0 < v < 1 for v in values)
    assert [v for _, v in logit["stage1_d_true"]] != [v for _, v in prob["stage1_d_true"]]


def test_the_generators_reconstruction_term_is_minimised():
    """Eq. (23) + (24) with the adversarial term off: R1 learns to denoise, so its reconstruction error falls
    (a sign or an inversion of the term makes it rise)."""
    log = _tiny_solo_fit(toy_spec(0.3), adv_weight=0.0, epochs_stage1=4, steps_per_epoch_stage1=50, log_every=10,
                         lr_gen=3e-3, gen_hidden=32, batch_size=128)
    rec = [v for _, v in log.curves["stage1_rec"]]
    assert rec[-1] < 0.5 * rec[0]


@pytest.mark.parametrize("masks", ["torch", "bits16"])
def test_the_dropout_masks_option_reaches_f_r_and_v(masks):
    """`dropout_masks` builds every dropout of an LMDP network (f, r̃, Ṽ) as it says: torch's, or the faster 16-bit
    masks (mutmut's lmdp_net_4, dropping the option, built the 16-bit ones under the default and survived: the same
    dropout, another random stream)."""
    from methods.lmdp import lmdp_net
    from methods.nets import Bits16Dropout

    cfg = get_method("solo-irl").config_cls(hidden=8, disc_dropout=(0.0, 0.5, 0.5, 0.0), dropout_masks=masks)
    drops = [type(m) for m in lmdp_net(3, cfg).modules() if isinstance(m, nn.Dropout | Bits16Dropout)]
    assert drops and set(drops) == {nn.Dropout if masks == "torch" else Bits16Dropout}


def test_amp_off_is_fp32_and_bf16_is_bf16_autocast():
    """`amp = "off"` (the default) runs the fits in fp32: no autocast (mutmut's autocast_6 enabled bf16 whatever
    the option said)."""
    from methods.lmdp import autocast

    x, w = torch.randn(4, 8), torch.randn(8, 3)
    with autocast(CPU, "off"):
        assert (x @ w).dtype == torch.float32
    with autocast(CPU, "bf16"):
        assert (x @ w).dtype == torch.bfloat16


@pytest.mark.parametrize("name", ["solo-irl", "logreg-irl"])
def test_amp_reaches_every_autocast_of_both_stages_and_bf16_casts_the_frozen_f_once(monkeypatch, name):
    """Every forward of a fit runs under the configured amp, and bf16 casts the frozen f once where stage 2 starts
    (mutmut's fit mutants that passed `None` to one stage's autocast, or skipped `cast_once`, survived: no fast test
    ran a bf16 fit)."""
    import methods.logreg_irl as logreg
    import methods.solo_irl as solo

    module = solo if name == "solo-irl" else logreg
    autocasts, casts = _calls(monkeypatch, module, "autocast"), _calls(monkeypatch, module, "cast_once")
    if name == "solo-irl":
        _solo(monkeypatch, {}, amp="bf16")
    else:
        _logreg(monkeypatch, [], amp="bf16")
    amps = [args[1] for args, _ in autocasts]
    # one autocast per forward site and step, so a site left out (stage 2's, say) shows in the count: SOLO-IRL's D
    # and G steps of each stage, 30 steps each (_solo); LogReg-IRL's one forward per step, 5 steps each (_logreg)
    assert len(amps) == (2 * 30 + 2 * 30 if name == "solo-irl" else 5 + 5)
    assert set(amps) == {"bf16"}
    assert len(casts) == 1


def test_the_init_option_reaches_f_r_and_v():
    """`init = "lecun_normal"` builds f, r̃ and Ṽ with zero biases, the default with torch's (mutmut's lmdp_net_6
    and lmdp_net_12 dropped it)."""
    from methods.lmdp import lmdp_net

    cfg_cls = get_method("logreg-irl").config_cls
    for init, zero in (("lecun_normal", True), ("torch", False)):
        biases = [m.bias for m in lmdp_net(3, cfg_cls(hidden=8, init=init)).modules() if isinstance(m, nn.Linear)]
        assert biases and all((torch.count_nonzero(b) == 0) == zero for b in biases), init


def test_a_noise_std_of_zero_is_allowed_and_a_negative_one_is_not():
    """σ = 0 is a point of Fig. 8's sweep (no noise at all); only σ < 0 is refused (mutmut's __post_init___4 refused 0)."""
    cfg_cls = get_method("solo-irl").config_cls
    assert cfg_cls(noise_std=0.0).noise_std == 0.0
    with pytest.raises(ValueError, match="noise_std must be ≥ 0"):
        cfg_cls(noise_std=-1e-9)


def test_the_stage2_fake_std_metric_is_of_the_next_state_generators_fakes(monkeypatch):
    """Under `fakes = generator` the stage-2 metric is R3's fakes' std over the expert's next states', not that of
    s′ + ν (mutmut's fit_403 reported the noisy states there). Recomputed from the fit's own R3 on its own inputs."""
    import methods.solo_irl as solo

    generators, real = [], solo.encoder_decoder

    def keep(*args, **kwargs):
        generators.append(real(*args, **kwargs))
        return generators[-1]

    monkeypatch.setattr(solo, "encoder_decoder", keep)
    demos = ring(20, 100, seed=1)
    method = get_method("solo-irl")
    cfg = method.config_cls(hidden=8, gen_hidden=8, gen_latent=2, disc_dropout=(0, 0, 0, 0), epochs_stage1=1,
                            steps_per_epoch_stage1=2, epochs_stage2=1, steps_per_epoch_stage2=2, batch_size=2000)
    log = RunLog()
    method.fit(Task(toy_spec(0.3), demos, None, CPU, None), cfg, 0, log)
    r3 = generators[2]  # R1 in stage 1, then R2 and R3
    noise = torch.randn(demos.obs.shape, generator=torch.Generator().manual_seed(5)) * 0.3
    with torch.no_grad():
        fakes = r3(torch.as_tensor(demos.obs, dtype=torch.float32) + noise).numpy()
    expected = fakes.std(0) / demos.next_obs.std(0)
    got = np.asarray(log.metrics["fake_std_over_expert_std_stage2_next"])
    np.testing.assert_allclose(got, expected, rtol=0.08)
    noisy_next = np.sqrt(1 + 0.09 / demos.next_obs.var(0))  # what s′ + ν would give: a 2-step R3 is far from it
    assert np.all(np.abs(got - noisy_next) > 0.2), (got, noisy_next)


def test_a_resumed_fit_records_the_wall_time_of_every_attempt(tmp_path, monkeypatch):
    """A checkpoint stores the seconds spent so far; a resumed attempt counts on from them (known answers on a fake
    clock: 10 s before the kill, 3 s after the resume → 13 s, whatever the clock reads at each start)."""
    import methods.lmdp as lmdp

    clock = [1000.0]
    monkeypatch.setattr(lmdp.time, "monotonic", lambda: clock[0])
    nets = _nets(0.2)
    totals = {"stage1": 30, "stage2": 50}
    path = tmp_path / "fit.pt"
    first = RunLog(started=990.0)
    lmdp.Checkpoint(path, every=10, generators={}).step("stage1", 30, totals, {"f": nets["f"]}, first)
    assert lmdp.Checkpoint.progress(path)[3] == pytest.approx(10.0)
    clock[0] = 5000.0  # a new process, another clock origin
    again = RunLog(started=5000.0)
    ckpt = lmdp.Checkpoint(path, every=10, generators={})
    assert ckpt.resume("stage1", {"f": nets["f"]}, again) == 30  # as a fit resumes: stage 1 is done
    assert again.started == pytest.approx(4990.0)
    assert ckpt.resume("stage2", nets, again) == 0  # and stage 2 starts from its beginning
    clock[0] = 5003.0
    ckpt.step("stage2", 20, totals, nets, again)
    assert lmdp.Checkpoint.progress(path)[3] == pytest.approx(13.0)


def test_fakes_without_a_generator_are_the_noisy_states_themselves():
    """`fakes = noisy_input`: x̃ = s + ν, so each dimension's std grows to √(var + σ²), a known ratio to the data's."""
    demos = ring(20, 100, seed=1)
    var = demos.obs.var(0)
    method = get_method("solo-irl")
    cfg = method.config_cls(hidden=8, gen_hidden=8, gen_latent=2, disc_dropout=(0, 0, 0, 0), epochs_stage1=1,
                            steps_per_epoch_stage1=2, epochs_stage2=1, steps_per_epoch_stage2=2, batch_size=2000,
                            fakes="noisy_input")
    log = RunLog()
    method.fit(Task(toy_spec(0.3), demos, None, CPU, None), cfg, 0, log)
    np.testing.assert_allclose(log.metrics["fake_std_over_expert_std_stage1"], np.sqrt(1 + 0.09 / var), rtol=0.04)
    var_next = demos.next_obs.var(0)  # stage 2's next-state fakes are s′ + ν too, in training and in the metric
    np.testing.assert_allclose(log.metrics["fake_std_over_expert_std_stage2_next"], np.sqrt(1 + 0.09 / var_next),
                               rtol=0.04)
    # each reconstruction term is then E‖ν‖ = σ√(π/2) in 2-D: one term in stage 1 (Eq. 24), two in stage 2 (Eq. 25)
    e_norm = 0.3 * np.sqrt(np.pi / 2)
    assert [v for _, v in log.curves["stage1_rec"]] == pytest.approx([e_norm] * 2, rel=0.05)
    assert [v for _, v in log.curves["stage2_rec"]] == pytest.approx([2 * e_norm] * 2, rel=0.05)


@pytest.mark.parametrize("name", ["solo-irl", "logreg-irl"])
def test_a_checkpoint_rebuilds_f_with_the_fits_own_leaky_slope(tmp_path, name):
    """`bench status --diagnose` scores a running fit from its checkpoint alone: the networks must come back with
    the slope the fit used (an ablation runs 0.2), not the default."""
    from methods.lmdp import Checkpoint

    method = get_method(name)
    sizes = dict(hidden=8, disc_dropout=(0, 0, 0, 0), epochs_stage1=1, steps_per_epoch_stage1=4, epochs_stage2=1,
                 steps_per_epoch_stage2=4, batch_size=16, leaky_slope=0.9)
    if name == "solo-irl":
        cfg = method.config_cls(**sizes, gen_hidden=8, gen_latent=2, normalize_obs=False)
        task = Task(toy_spec(0.3), ring(2, 10, seed=0), None, CPU, tmp_path)
    else:  # balanced batching: f's score carries no Eq. (11) correction
        cfg = method.config_cls(**sizes)
        task = Task(toy_spec(0.3), ring(2, 10, seed=0), ring(2, 10, seed=3), CPU, tmp_path)
    learned = method.fit(task, cfg, 0, RunLog())
    x = torch.as_tensor(far_from_ring(50, seed=2))
    f_saved = Checkpoint.networks(tmp_path / f"{name.replace('-', '_')}.pt")["f"](x)
    np.testing.assert_allclose(f_saved.numpy(), learned.reward.state_score(x.numpy()), rtol=1e-5, atol=1e-6)


# ---- LogReg-IRL's stage loops: which parameters move, with which rate and weight decay -------------------------


def _logreg(monkeypatch, steps: list, run_log: RunLog | None = None, baseline_episodes: int = 20, **cfg):
    """Fit LogReg-IRL on a tiny chain (20 expert episodes of 10 steps), each optimiser step recorded as (optimiser
    type, weight decay per group, learning rate per group, parameters moved per group)."""
    import methods.logreg_irl as logreg

    real_descend = logreg.descend

    def spy(opt, loss):
        before = [[p.detach().clone() for p in g["params"]] for g in opt.param_groups]
        real_descend(opt, loss)
        moved = [sum(not torch.equal(a, p.detach()) for a, p in zip(b, g["params"], strict=True))
                 for b, g in zip(before, opt.param_groups, strict=True)]
        steps.append((type(opt), [g["weight_decay"] for g in opt.param_groups], [g["lr"] for g in opt.param_groups],
                      moved))

    monkeypatch.setattr(logreg, "descend", spy)
    mdp = ChainLMDP()
    task = Task(toy_spec(0.3), mdp.sample(mdp.u_star, 20, 10, seed=0), mdp.sample(mdp.p_bar, baseline_episodes, 10, seed=1),
                CPU, None)
    small = dict(hidden=16, disc_dropout=(0, 0, 0, 0), epochs_stage1=1, steps_per_epoch_stage1=5, epochs_stage2=1,
                 steps_per_epoch_stage2=5, batch_size=32, lr_f=1e-3, lr_r=1e-3, lr_v=1e-3)
    method = get_method("logreg-irl")
    return method.fit(task, method.config_cls(**{**small, **cfg}), 0, run_log or RunLog()).reward


def test_logreg_irl_defaults_are_section_4s():
    cfg = get_method("logreg-irl").config_cls()
    assert (cfg.weight_decay, cfg.batch_size, cfg.batching, cfg.optimizer) == (1e-3, 1024, "balanced", "adam")


def test_logreg_irl_trains_f_then_r_and_v_each_at_its_own_rate(monkeypatch):
    steps: list = []
    reward = _logreg(monkeypatch, steps)
    stage1, stage2 = steps[:5], steps[5:]
    assert len(stage2) == 5 and all(len(moved) == 1 and moved[0] > 0 for *_, moved in stage1)
    assert all(len(moved) == 2 and min(moved) > 0 for *_, moved in stage2)  # r̃'s group, then Ṽ's
    assert not any(p.requires_grad for p in reward.f.parameters())  # f frozen in stage 2
    for frozen, group in (("lr_r", 0), ("lr_v", 1)):
        steps = []
        _logreg(monkeypatch, steps, **{frozen: 0.0})
        assert all(moved[group] == 0 and moved[1 - group] > 0 for *_, moved in steps[5:]), frozen
    steps = []
    _logreg(monkeypatch, steps, lr_f=0.0)
    assert all(moved == [0] for *_, moved in steps[:5]) and all(min(m) > 0 for *_, m in steps[5:])


@pytest.mark.parametrize("optimizer, cls", [("adam", torch.optim.Adam), ("adamw", torch.optim.AdamW)])
def test_logreg_irl_weight_decay_reaches_every_optimiser_of_both_stages(monkeypatch, optimizer, cls):
    steps: list = []
    _logreg(monkeypatch, steps, weight_decay=0.05, optimizer=optimizer, lr_f=4e-3, lr_r=2e-3, lr_v=3e-3)
    assert len(steps) == 10 and all(kind is cls and decay == [0.05] * len(decay) for kind, decay, *_ in steps), steps
    # and each network keeps its own rate with either optimiser (none falls back to the optimiser's default 1e-3)
    assert [lrs for _, _, lrs, _ in steps] == [[4e-3]] * 5 + [[2e-3, 3e-3]] * 5


def test_logreg_irl_logs_the_mean_d_on_each_class_of_the_batch_it_trained_on(monkeypatch):
    """Figs. 6–7's curves: at a stage's first step the logged D on "true" and "fake" samples is σ(logit)'s mean over
    that batch's expert and baseline samples (mutmut's fit_92 and fit_188 logged them without the labels: NaN)."""
    import methods.logreg_irl as logreg

    calls = _calls(monkeypatch, logreg, "cross_entropy")
    log = RunLog()
    _logreg(monkeypatch, [], run_log=log)
    for stage, first in (("stage1", 0), ("stage2", 5)):  # 5 steps per stage
        (logit, label, _), _ = calls[first]
        d = torch.sigmoid(logit.detach())
        assert log.curves[f"{stage}_d_true"][0] == (0, pytest.approx(d[label == 1].mean().item()))
        assert log.curves[f"{stage}_d_fake"][0] == (0, pytest.approx(d[label == 0].mean().item()))


@pytest.mark.parametrize("name", ["solo-irl", "logreg-irl"])
def test_a_fit_hands_rl_the_reward_source_and_gamma_it_was_configured_with(name):
    """`reward_source = "shaped"` makes RL train on r̃(s) + γṼ(s′) − Ṽ(s) with the config's γ (mutmut's fit_211,
    fit_223 and SOLO-IRL's fit_426, dropping γ or the source, survived under the default "r", which uses neither)."""
    mdp = ChainLMDP()
    demos = mdp.sample(mdp.u_star, 5, 10, seed=0)
    method = get_method(name)
    sizes = dict(hidden=8, disc_dropout=(0, 0, 0, 0), epochs_stage1=1, steps_per_epoch_stage1=2, epochs_stage2=1,
                 steps_per_epoch_stage2=2, batch_size=16, gamma=0.5, reward_source="shaped")
    if name == "solo-irl":
        task, cfg = Task(toy_spec(0.3), demos, None, CPU, None), method.config_cls(**sizes, gen_hidden=8, gen_latent=2)
    else:
        task = Task(toy_spec(0.3), demos, mdp.sample(mdp.p_bar, 5, 10, seed=1), CPU, None)
        cfg = method.config_cls(**sizes)
    learned = method.fit(task, cfg, 0, RunLog())
    s, s_next = np.eye(mdp.k, dtype=np.float32), np.roll(np.eye(mdp.k, dtype=np.float32), 1, axis=0)
    reward = learned.reward
    assert learned.reward_source == "shaped"
    np.testing.assert_allclose(reward.shaped(s, None, s_next),
                               reward.reward(s, None, s) + 0.5 * reward.value(s_next) - reward.value(s), rtol=1e-5,
                               atol=1e-6)


def test_the_refined_rule_scores_the_generators_output_not_the_state():
    """`reward_rule = "refined"` (ALOCC's test-time rule): f scores R1(s), r̃ and Ṽ score R2(s); the networks are the
    direct rule's, trained alike (same seed), so the refined reward equals the direct one at the generators'
    outputs (mutmut's fit_410–422, each breaking the composition, survived: nothing in the fast suite ran it)."""
    method = get_method("solo-irl")
    sizes = dict(hidden=8, gen_hidden=8, gen_latent=2, disc_dropout=(0, 0, 0, 0), epochs_stage1=1,
                 steps_per_epoch_stage1=3, epochs_stage2=1, steps_per_epoch_stage2=3, batch_size=16)
    demos, x = ring(3, 10, seed=0), far_from_ring(20, seed=2)
    direct = method.fit(Task(toy_spec(0.3), demos, None, CPU, None), method.config_cls(**sizes), 0, RunLog()).reward
    refined = method.fit(Task(toy_spec(0.3), demos, None, CPU, None),
                         method.config_cls(**sizes, reward_rule="refined"), 0, RunLog()).reward
    with torch.no_grad():
        r1_x, r2_x = (refined.f[0](torch.as_tensor(x)).numpy(), refined.r[0](torch.as_tensor(x)).numpy())
    assert not np.allclose(r1_x, x) and not np.allclose(r1_x, r2_x)  # two generators, neither the identity
    np.testing.assert_allclose(refined.state_score(x), direct.state_score(r1_x), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(refined.reward(x, None, x), direct.reward(r2_x, None, r2_x), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(refined.value(x), direct.value(r2_x), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("batching", ["balanced", "pooled"])
def test_logreg_irl_batching_reaches_the_sampler_and_both_stages_losses(monkeypatch, batching):
    """`batching` decides how a batch is filled (balanced: half expert whatever the counts; pooled: the counts'
    prior, here 20 expert against 60 baseline episodes) and which form of Eqs. (15)/(18) each stage's loss takes
    (dropping it from the sampler or from stage 1's loss, mutmut's fit_9 and fit_72, ran the other form)."""
    import methods.logreg_irl as logreg

    calls = _calls(monkeypatch, logreg, "cross_entropy")
    _logreg(monkeypatch, [], baseline_episodes=60, batching=batching)
    assert [args[2] for args, _ in calls] == [batching] * 10
    expert_share = [float(args[1].float().mean()) for args, _ in calls]
    if batching == "balanced":
        assert expert_share == [0.5] * 10
    else:
        assert abs(np.mean(expert_share) - 0.25) < 0.1  # 200 of 800 transitions are the expert's


def test_logreg_irl_pooled_fit_corrects_f_by_eq11_and_leaves_r_alone(monkeypatch):
    """Pooled batching: state_score = f + log(N_baseline / N_expert), here 60 × 10 baseline against 20 × 10 expert
    transitions (equal counts would give log 1 = 0 and hide a missing correction)."""
    import methods.logreg_irl as logreg

    mdp = ChainLMDP()
    task = Task(toy_spec(0.3), mdp.sample(mdp.u_star, 20, 10, seed=0), mdp.sample(mdp.p_bar, 60, 10, seed=1), CPU,
                None)
    cfg = logreg.LogRegIRLConfig(hidden=16, disc_dropout=(0, 0, 0, 0), epochs_stage1=1, steps_per_epoch_stage1=3,
                                 epochs_stage2=1, steps_per_epoch_stage2=3, batch_size=32, batching="pooled")
    log = RunLog()
    reward = logreg.LogRegIRL().fit(task, cfg, 0, log).reward
    x = np.eye(mdp.k, dtype=np.float32)
    with torch.no_grad():
        f = reward.f(torch.as_tensor(x)).squeeze(-1).numpy()
    assert log.metrics["log_ratio_correction"] == pytest.approx(math.log(3))
    np.testing.assert_allclose(reward.state_score(x), f + math.log(3), rtol=1e-5)
