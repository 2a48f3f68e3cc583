"""Benchmark environments: one typed spec per env (expert, RL on learned rewards, evaluation, SOLO-IRL noise).

The four envs of the paper's Table 1 have hand-written specs. Any other registered gymnasium id gets a spec
built from defaults: PPO (paper Table 3) for discrete actions, TD3 (paper Table 2) for continuous ones.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cache
from types import MappingProxyType
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np

from bench.core.errors import BenchError, comma_list
from bench.core.protocols import ProtocolName, protocol_of

BENCHMARK_ENVS = ("CartPole-v1", "BipedalWalker-v3", "Hopper-v5", "Walker2d-v5")

Protocol = ProtocolName  # how episodes end: `bench.core.protocols`


def _frozen(d: Mapping[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(d))


@dataclass(frozen=True)
class AlgoSpec:
    """An SB3 algorithm with its hyperparameters, as passed to its constructor.

    `hyperparams` may hold `"lin_<x>"` strings for linearly decaying schedules (rl-baselines3-zoo notation) and
    `action_noise_std` (Gaussian exploration noise for TD3, as a fraction of the action range).
    """

    algo: Literal["PPO", "TD3", "SAC"]
    timesteps: int
    n_envs: int = 1
    hyperparams: Mapping[str, Any] = field(default_factory=lambda: _frozen({}))
    normalize: bool = False
    """Train behind SB3's VecNormalize (running standardisation of observations and of rewards by the spread of
    the discounted return; rl-baselines3-zoo's `normalize: true`); the trained policy acts through the
    observation statistics as they were at the end of training."""
    source: str = ""
    """Where these settings come from (paper table, rl-baselines3-zoo), for the score card and the report."""

    def with_overrides(self, by_algo: Mapping[str, Mapping[str, Any]]) -> AlgoSpec:
        """This spec with a budget's hyperparameter overrides for its algorithm (`{"TD3": {...}}`) applied."""
        extra = by_algo.get(self.algo, {})
        if not extra:
            return self
        return replace(self, hyperparams=_frozen({**self.hyperparams, **extra}), source=f"{self.source} + budget")


# Paper Table 3 (PPO, chainerrl defaults otherwise, which equal SB3's defaults for the fields not listed).
PAPER_PPO = AlgoSpec(
    "PPO",
    timesteps=1_000_000,
    hyperparams=_frozen({"n_steps": 2048, "batch_size": 64, "ent_coef": 0.001, "gamma": 0.99}),
    source="paper Table 3",
)
# Paper Table 2 (TD3, chainerrl's train_td3.py otherwise: lr 1e-3, 400-300 nets, exploration noise 0.1).
PAPER_TD3 = AlgoSpec(
    "TD3",
    timesteps=1_000_000,
    hyperparams=_frozen(
        {
            "learning_starts": 10_000,
            "buffer_size": 1_000_000,
            "batch_size": 1000,
            "gamma": 0.99,
            "learning_rate": 1e-3,
            "action_noise_std": 0.1,
        }
    ),
    source="paper Table 2",
)


# RL setups a budget can name (`rl_algo`) in place of an env's paper settings.
RL_SETUPS: Mapping[str, AlgoSpec] = _frozen({
    # SB3's PPO defaults (those of the PPO paper's MuJoCo runs), written out so that every record names them.
    # Measured here (Walker2d-v5, protocol `fixed`, true reward, one thread): ~500 env steps per CPU-second,
    # against ~45 for TD3 256-256 batch 256, and at equal CPU time far ahead (see budgets.toml's `quick`).
    "ppo-normalized": AlgoSpec(
        "PPO",
        timesteps=1_000_000,
        n_envs=4,
        hyperparams=_frozen({"n_steps": 2048, "batch_size": 64, "n_epochs": 10, "learning_rate": 3e-4,
                             "gamma": 0.99, "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0}),
        normalize=True,
        source="SB3 PPO defaults, 4 envs, VecNormalize",
    ),
})


def rl_setup(name: str) -> AlgoSpec:
    if name not in RL_SETUPS:
        raise BenchError(f"unknown RL setup '{name}' (choose from {', '.join(RL_SETUPS)})")
    return RL_SETUPS[name]


@dataclass(frozen=True)
class NormalNoise:
    """Additive Gaussian noise ν ~ N(0, σ²). The paper writes N(μ, σ²), so its numbers are variances."""

    var: float
    kind: Literal["normal"] = "normal"

    @property
    def std(self) -> float:
        return float(np.sqrt(self.var))


@dataclass(frozen=True)
class LabelNoise:
    """Paper Appendix B.1 "Label" noise: s ← min(max(s + ν, 0), 1), ν ∈ {-1, 0, 1} with probabilities `probs`."""

    probs: tuple[float, float, float]
    kind: Literal["label"] = "label"


NoiseDim = NormalNoise | LabelNoise


@dataclass(frozen=True)
class NoiseSpec:
    """SOLO-IRL's additive noise ν (Eqs. 19–21): one entry per state dimension, or one entry for all."""

    dims: tuple[NoiseDim, ...]
    source: str = ""

    def for_dim(self, i: int) -> NoiseDim:
        return self.dims[0] if len(self.dims) == 1 else self.dims[i]

    def check(self, obs_dim: int, env_id: str) -> None:
        if len(self.dims) not in (1, obs_dim):
            raise BenchError(f"noise spec for {env_id} has {len(self.dims)} dims, the env has {obs_dim}")


def _bipedal_noise() -> NoiseSpec:
    """Paper Table 5, dimensions 1-based there, 0-based here: 8 and 13 are the leg-contact flags."""
    var = {4: 1e-4, 5: 1e-4, 9: 1e-4, 10: 1e-4}
    dims: list[NoiseDim] = []
    for i in range(24):
        if i in (8, 13):
            dims.append(LabelNoise((0.1, 0.8, 0.1)))
        else:
            dims.append(NormalNoise(var.get(i, 1e-2)))
    return NoiseSpec(tuple(dims), source="paper Table 5")


@dataclass(frozen=True)
class SealsEnv:
    """The `fixed` env is a seals env: `seals/CartPole-v0` is CartPole-v1 that never terminates, 500 steps,
    +1 only while pole and cart are within bounds (its observation space widens to |θ| ≤ π)."""

    seals_id: str

    def make(self, env_id: str, **kwargs: Any) -> gym.Env:
        import seals  # noqa: F401  (registers the seals/ ids)

        return gym.make(self.seals_id, **kwargs)


@dataclass(frozen=True)
class NoTermination:
    """The `fixed` env is the gymnasium env built with kwargs that switch termination off. seals' Hopper and
    Walker2d subclass the v4 envs, so for v5 the same semantics come from v5's own constructor
    (`terminate_when_unhealthy=False`); on v5 the healthy bonus is then paid only while healthy. Hopper's and
    Walker2d's `fixed` env of the first `fixed` grid (its records are kept, at other settings): the true reward then
    pays forward motion in any posture, and the env-reward ceiling's policy crawled."""

    kwargs: tuple[tuple[str, Any], ...]

    def make(self, env_id: str, **kwargs: Any) -> gym.Env:
        return gym.make(env_id, **{**dict(self.kwargs), **kwargs})


@dataclass(frozen=True)
class AbsorbAfterDone:
    """The `fixed` env continues after the env's own end in an absorbing state until the time limit: the
    terminal observation repeated, true reward 0 (seals' `AbsorbAfterDoneWrapper`, which it uses for
    MountainCar). The env's time limit stays outermost, so the horizon counts the absorbing steps too."""

    def make(self, env_id: str, **kwargs: Any) -> gym.Env:
        from gymnasium.wrappers import TimeLimit
        from seals.util import AbsorbAfterDoneWrapper

        horizon = gym.spec(env_id).max_episode_steps
        if horizon is None:
            raise BenchError(f"env '{env_id}' has no time limit, so the fixed-horizon protocol has no horizon")
        return TimeLimit(AbsorbAfterDoneWrapper(gym.make(env_id, **kwargs)), horizon)


@dataclass(frozen=True)
class AbsorbingBootstrapped:
    """A fall is an absorbing state whose value the learned reward decides (DAC, Kostrikov et al. 2019). Every
    episode that is scored, demonstrated or diagnosed is `AbsorbAfterDone`'s (the full horizon, the terminal
    observation frozen, true reward 0 after the fall), so its true return is the `paper` return of the same actions.
    RL on a learned reward trains in the env itself, termination on, and `bench.stages.reward_env` adds the
    absorbing state's discounted value γ·r(s_T, a, s_T)/(1 − γ) to the reward of each terminating step: the same
    discounted objective as the absorbing env, with no training sample spent absorbing (a learner that falls early
    spent 86% of Walker2d's samples there) and no termination leak (a constant +1 makes every fall worth exactly
    1/(1 − γ))."""

    tag: ClassVar[str] = "absorbing, bootstrapped in RL"
    """Enters the run key of every run under it (`fixed_env`), so no run at the earlier `fixed` semantics of the
    same env is taken for one of these."""
    file_tag: ClassVar[str] = "absorbing"
    """Ends the names of the data files (demonstrations, baseline, diagnostic episodes) collected under it."""

    def make(self, env_id: str, **kwargs: Any) -> gym.Env:
        return AbsorbAfterDone().make(env_id, **kwargs)


FixedHorizon = SealsEnv | NoTermination | AbsorbAfterDone | AbsorbingBootstrapped

AbsorbingInRL = Literal["stepped", "bootstrapped"]
"""How RL on a learned reward meets the absorbing state of an env that absorbs after its own end under `fixed`:
"stepped" through the absorbing tail inside the env (`AbsorbAfterDone`), or "bootstrapped" at the termination
(`AbsorbingBootstrapped`). The episodes that are scored, demonstrated and diagnosed are the same either way."""


@dataclass(frozen=True)
class EnvSpec:
    """Everything the pipeline needs to know about one environment."""

    env_id: str
    expert: AlgoSpec
    """How the expert is trained: settings that reach expert level on this stack (see `expert.source`)."""
    rl: AlgoSpec
    """RL on a learned reward at the paper budget (paper Tables 2–3, "the same settings" as the expert)."""
    noise: NoiseSpec
    eval_episodes: int = 1000
    """Paper Table 1 averages 1000 episodes; budgets lower this."""
    paper_scores: Mapping[str, float] = field(default_factory=lambda: _frozen({}))
    """Paper Table 1 for this env, by row name."""
    map_dims: tuple[int, int] = (0, 1)
    """Two observation dimensions for the state-distribution and reward-map figures (Figs. 3–5)."""
    map_labels: tuple[str, str] = ("obs[0]", "obs[1]")
    terminates_early: bool = True
    """Episodes can end before the time limit, so a positive reward alone pays for survival."""
    healthy_reward: float | None = None
    """The per-step bonus for staying upright inside the env's true reward (gymnasium's `healthy_reward`; not paid
    on the step that ends an episode), or None where there is none; CartPole's whole reward is survival, which the
    `constant` row measures."""
    survival_info: str | None = None
    """The step info entry holding the healthy bonus paid on that step (gymnasium v5's "reward_survive"): evaluation
    sums it, so a score splits into what staying upright paid and the rest (forward progress, control cost) under
    either protocol — under `fixed` the bonus is paid only on healthy steps, which the episode length cannot tell."""
    survival_is_the_reward: bool = False
    """The true reward is +1 for every step alive and nothing else (CartPole): survival is the task."""

    fixed_horizon: FixedHorizon | None = None
    """How this env is built under the `fixed` protocol; None: the default for its kind (`AbsorbAfterDone`)."""
    rl_absorbing_override: AbsorbingInRL | None = None
    """How RL treats the absorbing state where a budget chose otherwise than `fixed_horizon` does (its
    `absorbing_in_rl`, set through `with_absorbing_in_rl`); None: as `fixed_horizon` does."""
    protocol: Protocol = "paper"
    """The protocol this spec builds its env under (`under` picks it; experts always train under `paper`)."""

    @property
    def horizon(self) -> int:
        """The env's time limit in steps (gymnasium's registration): every `fixed` episode lasts this long."""
        return int(gym.spec(self.env_id).max_episode_steps)

    @property
    def survival_return(self) -> float | None:
        """The most the true reward pays for staying alive alone over the time limit, standing still (the healthy
        bonus, or CartPole's whole reward); None where survival alone earns nothing (BipedalWalker)."""
        if self.survival_is_the_reward:
            return float(self.horizon)
        return None if self.healthy_reward is None else self.healthy_reward * self.horizon

    def under(self, protocol: Protocol) -> EnvSpec:
        """This env under another protocol: every env it makes (RL, demonstrations, evaluation) follows it."""
        return replace(self, protocol=protocol_of(protocol).name)

    @property
    def is_fixed_horizon(self) -> bool:
        return protocol_of(self.protocol).fixed_horizon

    @property
    def ends_early(self) -> bool:
        """Episodes of this env, under this protocol, can end before the time limit (survival pays)."""
        return self.terminates_early and not self.is_fixed_horizon

    def make(self, **kwargs: Any) -> gym.Env:
        """The env every episode is scored, demonstrated and diagnosed in under this spec's protocol."""
        return _make(self.env_id, self.protocol, self.fixed_horizon, **kwargs)

    @property
    def absorbing_in_rl(self) -> AbsorbingInRL | None:
        """How RL meets the absorbing state of this env's `fixed` env (`AbsorbingInRL`): the budget's choice where it
        made one, else `fixed_horizon`'s own; None where the `fixed` env has no absorbing state (CartPole's seals
        env, the first `fixed` grid's `NoTermination`)."""
        fixed = self.fixed_horizon or AbsorbAfterDone()
        if not isinstance(fixed, AbsorbAfterDone | AbsorbingBootstrapped):
            return None
        return self.rl_absorbing_override or ("bootstrapped" if isinstance(fixed, AbsorbingBootstrapped) else "stepped")

    def with_absorbing_in_rl(self, choice: AbsorbingInRL | None) -> EnvSpec:
        """This env with RL meeting the absorbing state as a budget chose (None: as `fixed_horizon` does). Only an
        env whose `fixed` env absorbs has the choice; a choice equal to the env's own changes nothing (and no run
        key)."""
        if choice is None:
            return self
        own = replace(self, rl_absorbing_override=None).absorbing_in_rl
        if own is None:
            raise BenchError(f"absorbing_in_rl: {self.env_id}'s `fixed` env never ends an episode (no absorbing "
                             "state), so there is nothing to step through or bootstrap")
        return replace(self, rl_absorbing_override=None if choice == own else choice)

    @property
    def bootstraps_absorbing(self) -> bool:
        """RL on a learned reward trains in the env itself and bootstraps the absorbing state's value at each
        termination (`AbsorbingBootstrapped`, or a budget's `absorbing_in_rl`) instead of stepping through the
        absorbing tail."""
        return self.is_fixed_horizon and self.absorbing_in_rl == "bootstrapped"

    def make_for_rl(self, **kwargs: Any) -> gym.Env:
        """The env RL on a learned reward (or on the true reward) trains in: `make`'s, except where the absorbing
        state is bootstrapped (`bootstraps_absorbing`), where it is the env with its own termination."""
        if self.bootstraps_absorbing:
            return gym.make(self.env_id, **kwargs)
        return self.make(**kwargs)

    @property
    def revised_fixed_env(self) -> AbsorbingBootstrapped | None:
        """This env's `fixed` semantics where they changed after the first `fixed` grid, whose tags enter run keys
        and file names; None elsewhere, so the keys and files of every other run stay as they were."""
        if self.is_fixed_horizon and isinstance(self.fixed_horizon, AbsorbingBootstrapped):
            return self.fixed_horizon
        return None

    @property
    def spaces(self) -> tuple[gym.Space, gym.Space]:
        return _spaces(self.env_id, self.protocol, self.fixed_horizon)

    @property
    def obs_dim(self) -> int:
        return int(np.prod(self.spaces[0].shape))

    @property
    def discrete(self) -> bool:
        return isinstance(self.spaces[1], gym.spaces.Discrete)


def _make(env_id: str, protocol: Protocol, fixed: FixedHorizon | None, **kwargs: Any) -> gym.Env:
    if not protocol_of(protocol).fixed_horizon:
        return gym.make(env_id, **kwargs)
    return (fixed or AbsorbAfterDone()).make(env_id, **kwargs)


@cache
def _spaces(env_id: str, protocol: Protocol = "paper", fixed: FixedHorizon | None = None
            ) -> tuple[gym.Space, gym.Space]:
    env = _make(env_id, protocol, fixed)
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()


def _zoo_td3(timesteps: int, **extra: Any) -> AlgoSpec:
    hp = {"learning_starts": 10_000, "action_noise_std": 0.1, **extra}
    return AlgoSpec("TD3", timesteps=timesteps, hyperparams=_frozen(hp), source="rl-baselines3-zoo TD3")


_PAPER_ROWS = ("Expert", "Random", "LogReg-IRL", "SOLO-IRL", "Behavioral cloning", "RED")


def _paper(*values: float | None) -> Mapping[str, float]:
    return _frozen({k: v for k, v in zip(_PAPER_ROWS, values, strict=True) if v is not None})



SPECS: dict[str, EnvSpec] = {
    "CartPole-v1": EnvSpec(
        "CartPole-v1",
        expert=AlgoSpec(
            "PPO",
            timesteps=100_000,
            n_envs=8,
            hyperparams=_frozen(
                {
                    "n_steps": 32,
                    "batch_size": 256,
                    "gae_lambda": 0.8,
                    "gamma": 0.98,
                    "n_epochs": 20,
                    "ent_coef": 0.0,
                    "learning_rate": "lin_0.001",
                    "clip_range": "lin_0.2",
                }
            ),
            source="rl-baselines3-zoo PPO (reaches 500 in 1e5 steps)",
        ),
        rl=PAPER_PPO,
        noise=NoiseSpec((NormalNoise(1e-3),), source="paper B.1: N(0, 0.001)"),
        paper_scores=_paper(499.96, 22.50, 498.42, 449.11, 500.00, None),
        map_dims=(2, 3),
        map_labels=("pole angle θ (rad)", "pole angular velocity θ̇ (rad/s)"),
        survival_is_the_reward=True,
        fixed_horizon=SealsEnv("seals/CartPole-v0"),
    ),
    "BipedalWalker-v3": EnvSpec(
        "BipedalWalker-v3",
        expert=_zoo_td3(1_000_000, gamma=0.98, buffer_size=200_000, batch_size=256),
        rl=PAPER_TD3,
        noise=_bipedal_noise(),
        paper_scores=_paper(321.69, -99.61, -118.85, 226.16, 135.13, None),
        map_dims=(2, 4),  # as the paper's Figs. 3-5
        map_labels=("hull x-velocity (obs[2], scaled by the env)", "hip 1 angle (rad)"),
        fixed_horizon=AbsorbAfterDone(),  # seals has no BipedalWalker
    ),
    "Hopper-v5": EnvSpec(
        "Hopper-v5",
        expert=_zoo_td3(1_000_000),
        rl=PAPER_TD3,
        noise=NoiseSpec((NormalNoise(1e-5),), source="paper B.1: N(0, 0.00001)"),
        paper_scores=_paper(3682.28, 17.87, 5.30, 1084.46, 3677.99, 3633.72),
        map_dims=(5, 1),
        map_labels=("torso x-velocity (m/s)", "torso angle (rad)"),
        healthy_reward=1.0,  # gymnasium's default for Hopper-v5
        survival_info="reward_survive",
        fixed_horizon=AbsorbingBootstrapped(),
    ),
    "Walker2d-v5": EnvSpec(
        "Walker2d-v5",
        expert=_zoo_td3(1_000_000),
        rl=PAPER_TD3,
        noise=NoiseSpec((NormalNoise(1e-1),), source="paper B.1: N(0, 0.1)"),
        paper_scores=_paper(5272.42, 1.87, 376.44, 774.87, 4920.64, 3868.98),
        map_dims=(8, 1),
        map_labels=("torso x-velocity (m/s)", "torso angle (rad)"),
        healthy_reward=1.0,  # gymnasium's default for Walker2d-v5
        survival_info="reward_survive",
        fixed_horizon=AbsorbingBootstrapped(),
    ),
}


def get_spec(env_id: str) -> EnvSpec:
    """The spec of a benchmark env, or a default spec for any other registered gymnasium id."""
    if env_id in SPECS:
        return SPECS[env_id]
    if env_id not in gym.registry:
        known = ", ".join(BENCHMARK_ENVS)
        raise BenchError(f"unknown env '{env_id}': not a gymnasium id (benchmark envs: {known})")
    try:
        obs_space, act_space = _spaces(env_id)
    except Exception as e:  # an id can be registered but fail to build (missing extra, bad kwargs)
        raise BenchError(f"env '{env_id}' could not be created: {e}") from e
    if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
        raise BenchError(f"env '{env_id}' has a {type(obs_space).__name__} observation space; only flat Box works")
    if isinstance(act_space, gym.spaces.Discrete):
        algo = PAPER_PPO
    elif isinstance(act_space, gym.spaces.Box):
        algo = PAPER_TD3
    else:
        raise BenchError(f"env '{env_id}' has a {type(act_space).__name__} action space; Discrete or Box only")
    return EnvSpec(env_id, expert=algo, rl=algo, noise=NoiseSpec((NormalNoise(1e-3),), source="default"))


def resolve_envs(arg: str) -> list[str]:
    """`all` or a comma-separated list of ids; every id is checked before anything runs."""
    ids = list(BENCHMARK_ENVS) if arg.strip() == "all" else comma_list(arg, "--envs")
    if not ids:
        raise BenchError("no env given: use --envs all or a comma-separated list of gymnasium ids")
    for env_id in ids:
        get_spec(env_id)
    if len(set(ids)) != len(ids):
        twice = sorted({x for x in ids if ids.count(x) > 1})
        raise BenchError(f"--envs names {', '.join(twice)} twice (each env is one set of runs)")
    return ids
