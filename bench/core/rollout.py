"""Run a policy for whole episodes on several env copies at once, one batched policy call per step.

Episode i is reset with `seeds[i]`; the result does not depend on which env copy ran it. Shared by evaluation
(returns only) and demonstration collection (every transition).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from bench.core.envs import EnvSpec
from bench.core.policies import Policy


def absorbing(obs: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
    """Per transition (rows): is it in an absorbing state, the next state equal to the state in every dimension?
    The `fixed` protocol's absorbing wrapper repeats the terminal observation after the env's own end (a fall, or
    the end of BipedalWalker's track); a live step of the benchmark envs never repeats its state exactly."""
    flat = len(obs), -1
    return np.all(np.reshape(obs, flat) == np.reshape(next_obs, flat), axis=1)


@dataclass
class Episode:
    obs: list[np.ndarray] = field(default_factory=list)
    acts: list[np.ndarray] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    next_obs: list[np.ndarray] = field(default_factory=list)
    terminated: bool = False
    truncated: bool = False
    survival: float = 0.0
    """The healthy bonus paid over the episode (Σ of the step info's `EnvSpec.survival_info`; 0 where none)."""
    absorbing: int = 0
    """Steps spent in an absorbing state (`absorbing`): under `fixed`, BipedalWalker's steps after its fall."""

    @property
    def ret(self) -> float:
        return float(np.sum(self.rewards))

    def __len__(self) -> int:
        return len(self.rewards)


def true_next_obs(obs: np.ndarray, dones: np.ndarray, infos: list[dict]) -> np.ndarray:
    """s_{t+1} of each env's step: at an episode's end SB3 puts the reset observation in `obs` and the true final
    one in the info."""
    next_obs = obs.copy()
    for i, done in enumerate(dones):
        if done and "terminal_observation" in infos[i]:
            next_obs[i] = infos[i]["terminal_observation"]
    return next_obs


def terminated(dones: np.ndarray, infos: list[dict]) -> np.ndarray:
    """Per env: did its episode end by the env's own termination (a fall), not by the time limit? SB3's VecEnvs
    mark a truncation `TimeLimit.truncated` and bootstrap it themselves, as if the episode went on."""
    return np.array([bool(d) and not info.get("TimeLimit.truncated", False)
                     for d, info in zip(dones, infos, strict=True)], dtype=bool)


class TransitionVecEnv(VecEnvWrapper):
    """A VecEnv wrapper that knows each step's transition: the observations it started from (`last_obs`) and the
    actions taken (`last_actions`); a subclass's `step_wait` reads them with the step's outcome (`true_next_obs`)
    and then sets `last_obs` to the observations returned."""

    STEP_STATE = ("last_obs", "last_actions")
    """What it keeps between steps, which a checkpoint saves (`bench.core.snapshot`); a subclass with more adds it."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.last_obs: np.ndarray | None = None
        self.last_actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self.last_obs = self.venv.reset()
        return self.last_obs

    def step_async(self, actions: np.ndarray) -> None:
        self.last_actions = np.asarray(actions)
        self.venv.step_async(actions)


def rollout(
    policy: Policy, spec: EnvSpec, seeds: list[int], record: bool = False, n_envs: int = 8
) -> list[Episode]:
    """One episode per seed, in seed order. `record=False` keeps only rewards and end flags."""
    n_envs = max(1, min(n_envs, len(seeds)))
    envs = [spec.make() for _ in range(n_envs)]
    episodes = [Episode() for _ in seeds]
    current: dict[int, int] = {}  # env slot -> episode index
    obs: dict[int, np.ndarray] = {}
    next_episode = 0

    def start(slot: int) -> None:
        nonlocal next_episode
        if next_episode >= len(seeds):
            current.pop(slot, None)
            return
        i = next_episode
        next_episode += 1
        envs[slot].action_space.seed(seeds[i])
        obs[slot], _ = envs[slot].reset(seed=seeds[i])
        current[slot] = i

    try:
        for slot in range(n_envs):
            start(slot)
        while current:
            slots = sorted(current)
            actions = policy.act(np.stack([obs[s] for s in slots]))
            for slot, action in zip(slots, actions, strict=True):
                ep = episodes[current[slot]]
                nxt, reward, terminated, truncated, info = envs[slot].step(action)
                ep.rewards.append(float(reward))
                ep.absorbing += int(absorbing(obs[slot][None], np.asarray(nxt)[None])[0])
                if spec.survival_info is not None:
                    ep.survival += float(info.get(spec.survival_info, 0.0))  # absorbing steps: no info, no bonus
                if record:
                    ep.obs.append(obs[slot])
                    ep.acts.append(np.asarray(action))
                    ep.next_obs.append(nxt)
                obs[slot] = nxt
                if terminated or truncated:
                    ep.terminated, ep.truncated = bool(terminated), bool(truncated)
                    start(slot)
    finally:
        for env in envs:
            env.close()
    return episodes
