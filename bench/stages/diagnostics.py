"""Reward quality without RL: does a learned reward rank held-out expert states above random-policy states?

Held-out expert states come from expert episodes with seeds no method saw; random-policy states from the
uniform random baseline. ROC-AUC 1 means every expert state scores above every random one; 0.5 is chance;
below 0.5 the reward is inverted.
"""

from __future__ import annotations

import numpy as np
from scipy import stats
from sklearn.metrics import roc_auc_score

from bench.core.demos import Demonstrations, distance_from
from bench.core.envs import EnvSpec
from bench.core.policies import Policy
from bench.core.true_rewards import ObservedTrueReward


def auc(expert_scores: np.ndarray, other_scores: np.ndarray) -> float:
    y = np.r_[np.ones(len(expert_scores)), np.zeros(len(other_scores))]
    return float(roc_auc_score(y, np.r_[expert_scores, other_scores]))


class NoisyPolicy:
    """The expert with probability 1 − ε, a uniform random action otherwise: "noisy expert" states and rewards."""

    def __init__(self, expert: Policy, random: Policy, epsilon: float, seed: int) -> None:
        self.expert, self.random, self.epsilon = expert, random, epsilon
        self.rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        a, b = np.asarray(self.expert.act(obs)), np.asarray(self.random.act(obs))
        pick = self.rng.random(len(obs)) < self.epsilon
        return np.where(pick.reshape(-1, *([1] * (a.ndim - 1))), b.astype(a.dtype), a)


class GaussianNoisePolicy:
    """The expert's action plus Gaussian noise of std `scale` × half the action range, clipped to the range: a
    continuous-action rung of the policy ladder."""

    def __init__(self, expert: Policy, space, scale: float, seed: int) -> None:
        self.expert, self.space, self.scale = expert, space, scale
        self.rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        a = np.asarray(self.expert.act(obs), dtype=np.float64)
        half = (self.space.high - self.space.low) / 2
        noisy = a + self.rng.normal(size=a.shape) * self.scale * half
        return np.clip(noisy, self.space.low, self.space.high).astype(self.space.dtype)


LADDER = (0.0, 0.1, 0.25, 0.5, 0.75, 1.0)
"""The policy ladder's rungs: the expert with noise of growing scale, from none to the uniform random policy (1.0):
ε of ε-greedy for discrete actions, the Gaussian noise's std in half action ranges for continuous ones. Their true
returns fall down the ladder (mostly: the report shows them), so a reward that orders the rungs as the true reward
does ranks behaviours, not only states."""


def ladder_policy(expert: Policy, random: Policy, space, noise: float, seed: int) -> Policy:
    """One rung of `LADDER`."""
    import gymnasium as gym

    if noise >= 1.0:
        return random
    if isinstance(space, gym.spaces.Discrete) or noise == 0.0:
        return NoisyPolicy(expert, random, noise, seed)
    return GaussianNoisePolicy(expert, space, noise, seed)


def ladder_diagnostics(model, rungs: list[Demonstrations], gamma: float) -> dict:
    """Each rung's mean true return (as collected), mean learned-reward return and mean discounted learned-reward
    return (RL's γ), and Kendall's τ of each learned one with the true ones (`bench.stages.epic.ladder_agreement`:
    1 the same order, −1 reversed; None where either has no spread); and what it pays the ladder's falls
    (`fall_diagnostics`)."""
    from bench.stages.epic import ladder_agreement

    true = np.array([d.episode_returns.mean() for d in rungs])
    rewards = ladder_rewards(model, rungs)
    learned = np.array([np.mean([r[ep].sum() for ep in d.episodes()]) for d, r in zip(rungs, rewards, strict=True)])
    discounted = np.array([discounted_returns(r, d, gamma).mean() for d, r in zip(rungs, rewards, strict=True)])
    return {"ladder_true_return": true.tolist(), "ladder_learned_return": learned.tolist(),
            "ladder_discounted_return": discounted.tolist(), "ladder_tau": ladder_agreement(true, learned),
            "ladder_tau_discounted": ladder_agreement(true, discounted), **fall_diagnostics(rungs, rewards)}


def ladder_rewards(model, rungs: list[Demonstrations]) -> list[np.ndarray]:
    """The learned reward of every transition of each rung."""
    return [model.reward(d.obs, d.acts, d.next_obs) for d in rungs]


def fall_diagnostics(rungs: list[Demonstrations], rewards: list[np.ndarray]) -> dict:
    """Does the learned reward pay the ladder's falls? Where a fall is absorbing (`fixed`: the terminal observation
    repeated), each ladder episode that falls enters its absorbing state at s_T; the learned reward there,
    r(s_T, a, s_T) with a the rung's own action at s_T (RL's bootstrap takes its policy's), is what staying absorbed
    earns per step. Beside it, the expert rung's (`LADDER`'s noise 0) mean reward per live step: a fall pays where
    the first is the larger. `ladder_falls` counts the falls (0 where none absorbs: both means None), and is what
    `bench backfill` looks for."""
    falls = []
    for d, r in zip(rungs, rewards, strict=True):
        absorbing = d.absorbing
        falls += [float(r[ep][np.argmax(absorbing[ep])]) for ep in d.episodes() if absorbing[ep].any()]
    live = rewards[0][~rungs[0].absorbing]
    return {"ladder_falls": len(falls), "ladder_fall_reward": float(np.mean(falls)) if falls else None,
            "ladder_expert_live_reward": float(live.mean()) if falls and len(live) else None}


EPIC_TRANSITIONS = 4096
"""Ladder transitions (drawn once, fixed seed) that the EPIC distance correlates the canonical rewards over."""
EPIC_DRAWS = 256
"""Independent (S, A, S′) draws from the ladder that each expectation of the canonical reward averages."""
EPIC_SEED = 0


def epic_diagnostics(model, rungs: list[Demonstrations], true: ObservedTrueReward, gamma: float) -> dict:
    """The EPIC distance (`bench.stages.epic.epic_distance`, RL's γ) between the learned reward and the env's true
    reward written as a function of (s, a, s′) (`bench.core.true_rewards`), the policy ladder's transitions as the
    coverage distribution (its mixture of expert, noisy and random behaviour, as the EPIC paper's); with the Pearson
    correlation of that function with the env's recorded rewards on the same transitions, which says how far the
    distance is to the env's reward where the function is not exact (None where the recorded reward is constant)."""
    from bench.stages.epic import coverage, epic_distance

    obs, acts, next_obs = (np.concatenate([getattr(d, k) for d in rungs]) for k in ("obs", "acts", "next_obs"))
    recorded = np.concatenate([d.rewards for d in rungs])
    written = true.reward(obs, acts, next_obs)
    fidelity = (float(stats.pearsonr(written, recorded).statistic)
                if np.std(recorded) > 0 and np.std(written) > 0 else None)
    rng = np.random.default_rng(EPIC_SEED)
    pick = rng.choice(len(obs), min(EPIC_TRANSITIONS, len(obs)), replace=False)
    cover = coverage(obs, acts, seed=EPIC_SEED + 1, draws=EPIC_DRAWS)
    distance = epic_distance(model.reward, true.reward, obs[pick], acts[pick], next_obs[pick], cover, gamma)
    return {"epic_distance": distance, "epic_true_reward_exact": true.exact, "epic_true_reward_pearson": fidelity}


def _correlations(model, sets: list[Demonstrations]) -> dict:
    learned = np.concatenate([model.reward(d.obs, d.acts, d.next_obs) for d in sets])
    true = np.concatenate([d.rewards for d in sets])
    if np.std(true) == 0 or np.std(learned) == 0:
        return {}  # e.g. CartPole: the true reward is 1 on every step, nothing to correlate with
    return {"pearson_true_reward": float(stats.pearsonr(learned, true).statistic),
            "spearman_true_reward": float(stats.spearmanr(learned, true).statistic)}


def reward_map(model, spec: EnvSpec, start: np.ndarray, expert: Policy, *state_sets: np.ndarray, n: int = 41
               ) -> dict:
    """The learned reward over a grid of the env's two map dimensions, all others fixed at a start state
    (the paper's Figs. 4–5); actions, where the reward needs them, are the expert's at each grid state. The grid
    covers the 0.5–99.5 percentile box of each set of states (the union of the boxes, padded by 10%)."""
    i, j = spec.map_dims
    lo = np.min([np.percentile(s[:, [i, j]], 0.5, axis=0) for s in state_sets], axis=0)
    hi = np.max([np.percentile(s[:, [i, j]], 99.5, axis=0) for s in state_sets], axis=0)
    pad = 0.1 * np.maximum(hi - lo, 1e-3)
    xs, ys = np.linspace(lo[0] - pad[0], hi[0] + pad[0], n), np.linspace(lo[1] - pad[1], hi[1] + pad[1], n)
    grid = np.tile(start.astype(np.float32), (n * n, 1))
    gx, gy = np.meshgrid(xs, ys)
    grid[:, i], grid[:, j] = gx.ravel(), gy.ravel()
    values = model.reward(grid, expert.act(grid), grid).reshape(n, n)
    return {"x": xs, "y": ys, "reward": values, "start": start, "dims": np.array([i, j])}


def lift_by_dimension(score, held_out: Demonstrations, random: Demonstrations, seed: int = 0) -> list[float]:
    """Which state dimensions make random-policy states score high? Per dimension i: the mean change of
    `score(obs, acts, next_obs)` when held-out expert transitions take dimension i of s and s' from random-policy
    transitions (drawn with a fixed seed), every other dimension and the expert's action kept. Positive: that
    dimension's random-policy values raise the score; a reward that ranks expert states first has negative lifts.
    One swap at a time, so the lifts need not add up to the expert–random gap where the score is not additive."""
    pick = np.random.default_rng(seed).integers(0, len(random), len(held_out))
    base = np.mean(score(held_out.obs, held_out.acts, held_out.next_obs))
    lifts = []
    for i in range(held_out.obs.shape[1]):
        obs, next_obs = held_out.obs.copy(), held_out.next_obs.copy()
        obs[:, i], next_obs[:, i] = random.obs[pick, i], random.next_obs[pick, i]
        lifts.append(float(np.mean(score(obs, held_out.acts, next_obs)) - base))
    return lifts


def discounted_return(rewards: np.ndarray, gamma: float) -> float:
    """Σ_t γ^t r_t of one episode's rewards."""
    return float(np.sum(rewards * gamma ** np.arange(len(rewards))))


def discounted_returns(rewards: np.ndarray, demos: Demonstrations, gamma: float) -> np.ndarray:
    """Σ_t γ^t r_t of each episode of `demos`, for per-transition `rewards` in the demos' order."""
    return np.array([discounted_return(rewards[ep], gamma) for ep in demos.episodes()])


def reward_diagnostics(
    model,
    held_out: Demonstrations,
    random: Demonstrations,
    noisy: Demonstrations | None = None,
    train: Demonstrations | None = None,
    gamma: float | None = None,
) -> dict:
    """AUC and means of the reward (and of f where the model has one) on held-out expert vs random-policy
    transitions; Pearson/Spearman with the true reward over expert, random and noisy-expert transitions.

    With the training demos, also the Spearman correlation of the reward with a state's distance from them,
    over held-out expert and random states: near −1 the reward falls off away from the expert data, as a
    one-class reward should; near +1 it grows with novelty, i.e. it is inverted.

    Per state dimension, `lift_by_dimension` of the reward (and of f), with the std of the reward over held-out
    expert and random transitions to put the lifts in units the report can compare across methods.

    With RL's discount `gamma`, the mean discounted learned-reward return of a held-out expert episode and of a
    random-policy episode: what RL on this reward maximises, with termination kept. A reward that ranks expert
    states first can still pay a short random episode more than a long expert one (rewards high near failure),
    and a reward that ranks them last can still pay more for surviving (positive everywhere): the state AUC alone
    does not say which behaviour RL will be pushed toward; these two numbers do, for these two behaviours."""
    e_r = model.reward(held_out.obs, held_out.acts, held_out.next_obs)
    b_r = model.reward(random.obs, random.acts, random.next_obs)
    out = {
        "auc_reward_expert_vs_random": auc(e_r, b_r),
        "mean_reward_expert": float(np.mean(e_r)),
        "mean_reward_random": float(np.mean(b_r)),
    }
    scores = np.r_[e_r, b_r]
    out["reward_std_expert_and_random"] = float(np.std(scores))
    out["reward_lift_by_dim"] = lift_by_dimension(model.reward, held_out, random)
    if gamma is not None:
        out["discounted_return_expert"] = float(discounted_returns(e_r, held_out, gamma).mean())
        out["discounted_return_random"] = float(discounted_returns(b_r, random, gamma).mean())
        out["gamma"] = gamma
    if hasattr(model, "state_score"):
        e_f, b_f = model.state_score(held_out.obs), model.state_score(random.obs)
        out["auc_f_expert_vs_random"] = auc(e_f, b_f)
        out["f_std_expert_and_random"] = float(np.std(np.r_[e_f, b_f]))
        out["f_lift_by_dim"] = lift_by_dimension(lambda o, a, n: model.state_score(o), held_out, random)
    if train is not None and np.std(scores) > 0:  # a constant reward has no ranking to correlate
        dist = distance_from(train.obs, np.concatenate([held_out.obs, random.obs]))
        out["spearman_reward_distance"] = float(stats.spearmanr(scores, dist).statistic)
    return {**out, **_correlations(model, [held_out, random] + ([noisy] if noisy is not None else []))}
