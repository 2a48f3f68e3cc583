import dataclasses

import numpy as np
import pytest
import torch

from bench.core.envs import get_spec
from bench.stages.evaluate import evaluate
from methods import available, get_method, register
from methods.base import NEEDS, RunLog, Task
from methods.nets import table4_mlp


@pytest.mark.parametrize("name", list(available()))
def test_registered_methods_conform(name):
    method = get_method(name)
    assert method.name == name and method.needs <= set(NEEDS) and method.description
    assert method.returns in ("policy", "reward")
    cfg = method.config_cls()  # paper defaults need no arguments
    assert dataclasses.is_dataclass(cfg)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fields = dataclasses.fields(cfg)
        setattr(cfg, fields[0].name if fields else "anything", None)  # frozen, with or without fields


def test_duplicate_registration_is_refused():
    cls = type(get_method("bc"))
    clone = type("Clone", (), {"name": "bc", "needs": frozenset(), "returns": "policy", "config_cls": cls.config_cls})
    with pytest.raises(ValueError, match="registered twice"):
        register(clone)
    bogus = type("Bogus", (), {"name": "bogus", "needs": frozenset({"telepathy"}), "returns": "policy"})
    with pytest.raises(ValueError, match="unknown needs"):
        register(bogus)


def test_table4_network_shape_and_dropout():
    net = table4_mlp(4, 1, 1024, (0.0, 0.7, 0.7, 0.0))
    linear = [m for m in net if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linear] == [(4, 1024), (1024, 1024), (1024, 1024), (1024, 1)]
    assert [m.p for m in net if isinstance(m, torch.nn.Dropout)] == [0.7, 0.7]


def _task(demos, tmp_path, env_id="CartPole-v1"):
    return Task(spec=get_spec(env_id), demos=demos, baseline=None, device=torch.device("cpu"), workdir=tmp_path)


def test_bc_clones_a_perfect_cartpole_controller(tmp_path, cartpole_demos):
    bc = get_method("bc")
    cfg = bc.config_cls(hidden=64, epochs=15, steps_per_epoch=20, batch_size=256, lr=1e-3)
    log = RunLog()
    learned = bc.fit(_task(cartpole_demos, tmp_path), cfg, seed=0, log=log)
    losses = [v for _, v in log.curves["loss"]]
    assert losses[-1] < 0.5 * losses[0]
    assert evaluate(learned.policy, get_spec("CartPole-v1"), 5, seed=0).mean > 400


def test_bc_continuous_regresses_and_clips(tmp_path):
    """A linear Pendulum 'expert' a = clip(-2θ̇ ...) is learned; outputs stay inside the action bounds."""
    from bench.core.demos import Demonstrations

    rng = np.random.default_rng(0)
    n = 2048
    obs = rng.uniform(-1, 1, size=(n, 3)).astype(np.float32)
    acts = np.clip(obs[:, :1] * 1.5, -2, 2).astype(np.float32)
    nxt = np.roll(obs, -1, axis=0)
    demos = Demonstrations(obs, nxt, acts, np.zeros(n), np.zeros(n, bool), np.zeros(n, bool), np.array([n]))
    bc = get_method("bc")
    cfg = bc.config_cls(hidden=64, epochs=20, steps_per_epoch=25, batch_size=256, lr=1e-3, dropout=(0, 0, 0, 0))
    learned = bc.fit(_task(demos, tmp_path, "Pendulum-v1"), cfg, seed=0, log=RunLog())
    pred = learned.policy.act(obs)
    assert np.mean((pred - acts) ** 2) < 0.01
    assert np.all(np.abs(learned.policy.act(obs * 100)) <= 2.0)


def _sign_task(n: int = 4096, seed: int = 0):
    """A tiny discrete task (CartPole's spaces) whose label is the sign of a dimension that spans 0.01, beside three
    dimensions of noise ~1000× wider: the scales of a MuJoCo state (Hopper's spreads run from 0.01 to 6.1)."""
    from bench.core.demos import Demonstrations

    rng = np.random.default_rng(seed)
    obs = np.column_stack([rng.normal(0, 0.01, n), rng.normal(0, 10, n), rng.normal(5, 10, n),
                           rng.normal(-3, 10, n)]).astype(np.float32)
    acts = (obs[:, 0] > 0).astype(np.int64)
    demos = Demonstrations(obs, np.roll(obs, -1, axis=0), acts, np.zeros(n), np.zeros(n, bool), np.zeros(n, bool),
                           np.array([n]))
    return demos, obs, acts


def _accuracy(policy, seed: int = 1) -> float:
    _, obs, acts = _sign_task(2048, seed)  # held-out states of the same task
    return float(np.mean(policy.act(obs) == acts))


def test_bc_with_standardised_inputs_learns_a_narrow_dimension_that_a_raw_one_misses(tmp_path):
    """The label lives in the narrowest dimension. With `normalize_obs` BC reads it (held-out accuracy ≥ 0.95); on
    raw inputs the same steps leave it near chance, which is why quick standardises. A BC that ignored its
    observations, or trained on shuffled actions, scores ~0.5 either way and fails the first assertion."""
    demos, _, _ = _sign_task()
    bc = get_method("bc")
    settings = dict(hidden=64, epochs=10, steps_per_epoch=20, batch_size=256, lr=1e-3, dropout=(0, 0, 0, 0))
    task = _task(demos, tmp_path)
    standardised = bc.fit(task, bc.config_cls(**settings, normalize_obs=True), seed=0, log=RunLog())
    raw = bc.fit(task, bc.config_cls(**settings), seed=0, log=RunLog())
    assert _accuracy(standardised.policy) >= 0.95
    assert _accuracy(raw.policy) < 0.8
    net = standardised.policy.net
    with torch.no_grad():
        z = net[0](torch.as_tensor(demos.obs))  # the standardisation: the demonstrations' own mean and std
    np.testing.assert_allclose(z.mean(0).numpy(), 0, atol=1e-4)
    np.testing.assert_allclose(z.std(0, unbiased=False).numpy(), 1, atol=1e-3)


def test_imitation_bc_cross_check_learns_the_same_task(tmp_path):
    """imitation's own BC (the `bc-imitation` row: its tuned policy with a running normalisation) on the same task."""
    demos, _, _ = _sign_task()
    method = get_method("bc-imitation")
    log = RunLog()
    learned = method.fit(_task(demos, tmp_path), method.config_cls(n_epochs=3), seed=0, log=log)
    assert _accuracy(learned.policy) >= 0.9
    losses = [v for _, v in log.curves["loss"]]
    assert len(losses) == 3 and losses[-1] < losses[0]


class _OnlyR:
    def reward(self, obs, acts, next_obs):
        return np.zeros(len(obs))


class _Shaped(_OnlyR):
    def shaped(self, obs, acts, next_obs):
        return np.ones(len(obs))

    def state_score(self, obs):
        return np.ones(len(obs))


def test_what_rl_trains_on_is_checked_when_fit_returns_not_when_rl_starts():
    from methods.base import Learned

    assert Learned(reward=_OnlyR()).reward_source == "r"
    assert Learned(reward=_Shaped(), reward_source="logit").reward_source == "logit"
    with pytest.raises(ValueError, match="needs a reward with shaped"):
        Learned(reward=_OnlyR(), reward_source="shaped")  # a method that picks "shaped" without shaped()
    with pytest.raises(ValueError, match="is not one of"):
        Learned(reward=_Shaped(), reward_source="shapd")
    with pytest.raises(ValueError, match="no reward model"):
        Learned(reward=object())
    with pytest.raises(ValueError, match="a policy has no reward"):
        Learned(policy=object(), reward_source="logit")


def test_a_reward_kept_in_half_precision_loads_as_the_same_reward_at_half_the_size(tmp_path):
    from methods.base import load_reward
    from methods.lmdp import StateReward

    torch.manual_seed(0)
    f, r, v = (table4_mlp(4, 1, 64) for _ in range(3))
    reward = StateReward(f, r, v, 0.99, torch.device("cpu"))
    reward.save(tmp_path / "full.pt")
    reward.save(tmp_path / "half.pt", half=True)
    assert (tmp_path / "half.pt").stat().st_size < 0.7 * (tmp_path / "full.pt").stat().st_size
    assert reward.f[0].weight.dtype == torch.float32  # saving a copy leaves the reward itself as it was
    obs = np.random.default_rng(0).normal(size=(256, 4)).astype(np.float32)
    full, half = load_reward(tmp_path / "full.pt"), load_reward(tmp_path / "half.pt")
    for quantity in ("reward", "shaped"):
        a, b = (getattr(x, quantity)(obs, None, obs[::-1].copy()) for x in (full, half))
        np.testing.assert_allclose(b, a, atol=2e-3 * np.abs(a).max())
        assert not np.array_equal(a, b)  # it is the rounded copy, not the same file


def _red_reward():
    import gymnasium as gym

    from methods.red import REDReward, _Features

    torch.manual_seed(0)
    space = gym.spaces.Box(-1, 1, (2,))
    nets = [table4_mlp(6, 8, 32) for _ in range(2)]
    return REDReward(*nets, _Features(space, state_only=False), sigma=3.0, device=torch.device("cpu"))


def _imitation_reward():
    import gymnasium as gym
    from imitation.rewards.reward_nets import BasicShapedRewardNet

    from methods.adversarial import ImitationReward

    torch.manual_seed(0)
    net = BasicShapedRewardNet(gym.spaces.Box(-5, 5, (4,)), gym.spaces.Box(-1, 1, (2,)))
    return ImitationReward(net)


@pytest.mark.parametrize("make", [_red_reward, _imitation_reward])
def test_every_built_in_learned_reward_is_kept_in_half_precision_and_read_back(make, tmp_path):
    """What `keep_learned_reward` commits: RED's and AIRL's rewards too, not only the LMDP methods' (the reward
    diagnostics of a later session read them instead of relearning)."""
    from methods.base import SavableReward, load_reward

    reward = make()
    assert isinstance(reward, SavableReward)
    reward.save(tmp_path / "half.pt", half=True)
    back = load_reward(tmp_path / "half.pt")
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(64, 4)).astype(np.float32)
    acts = rng.uniform(-1, 1, size=(64, 2)).astype(np.float32)
    a, b = reward.reward(obs, acts, obs[::-1].copy()), back.reward(obs, acts, obs[::-1].copy())
    assert np.std(a) > 0  # a reward that varies, so that equality means something
    np.testing.assert_allclose(b, a, atol=3e-3 * np.abs(a).max())


def test_load_reward_refuses_a_file_that_holds_no_reward(tmp_path):
    from bench.core.errors import BenchError
    from methods.base import load_reward

    torch.save({"not": "a reward"}, tmp_path / "x.pt")
    with pytest.raises(BenchError, match="not a saved reward"):
        load_reward(tmp_path / "x.pt")
