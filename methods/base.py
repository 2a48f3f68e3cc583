"""The method interface: what a method is given (`Task`), what it returns (`Learned`), what it logs (`RunLog`).

A method is one class in one file under methods/, registered with `@register`. It never imports the runner,
the store or the report.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal, Protocol, get_args, runtime_checkable

import numpy as np
import torch

from bench.core.demos import Demonstrations
from bench.core.envs import EnvSpec
from bench.core.policies import Policy

NEEDS: dict[str, str] = {
    "expert_states": "expert states (s, s')",
    "expert_actions": "expert state-action pairs",
    "env": "env interaction while learning",
    "baseline": "baseline (random-policy) trajectories",
    "expert_policy": "the expert policy, queried on the learner's states",
}


@runtime_checkable
class RewardModel(Protocol):
    """A learned reward, evaluated in batches: obs (n, |S|), acts (n,) or (n, |A|), next_obs (n, |S|) → (n,).

    State-only rewards ignore `acts`."""

    def reward(self, obs: np.ndarray, acts: np.ndarray, next_obs: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class ShapedRewardModel(RewardModel, Protocol):
    """An LMDP reward (SOLO-IRL, LogReg-IRL): besides r̃, the shaped reward r̃(s) + γṼ(s') − Ṽ(s) and the
    state score f(s), the two other quantities RL can train on."""

    def shaped(self, obs: np.ndarray, acts: np.ndarray | None, next_obs: np.ndarray) -> np.ndarray: ...

    def state_score(self, obs: np.ndarray) -> np.ndarray: ...


class SavedReward:
    """A learned reward saved whole in one file and read back by `load_reward`: every torch module among its
    attributes, and its plain fields. Built-in learned rewards derive from it; a third-party reward may too (or
    implement `save`/`restore` itself): the harness then keeps it beside the run's record, and `bench rl-length`
    can train RL on it again. A reward that is not one is never saved, and `rl-length` says so.

    The file is data (`methods.saving`): loading it rebuilds the reward from its description and runs no code."""

    device: torch.device

    def _modules(self) -> list[torch.nn.Module]:
        return [v for v in vars(self).values() if isinstance(v, torch.nn.Module)]

    def save(self, path: Path, half: bool = False) -> None:
        """`half`: every floating-point tensor in float16, half the size (the copy a repository keeps); it is
        read back in float32, equal to the full reward to float16's precision."""
        from methods import saving

        saving.save(self, path, half)

    def restore(self, device: torch.device) -> None:
        """After loading: computes in float32 on `device`, as the reward that was saved did."""
        self.device = device
        for net in self._modules():
            net.float().to(device)


@runtime_checkable
class SavableReward(RewardModel, Protocol):
    """What the harness needs to keep a learned reward: `save(path, half)`, and `restore(device)` after
    `load_reward` has read it."""

    def save(self, path: Path, half: bool = False) -> None: ...

    def restore(self, device: torch.device) -> None: ...


def load_reward(path: Path, device: torch.device | None = None) -> SavableReward:
    """A reward a `SavableReward.save` wrote (`methods.saving`: read as data, never unpickled)."""
    from methods import saving

    reward = saving.load(path)
    if not isinstance(reward, SavableReward):
        raise TypeError(f"{path} holds a {type(reward).__name__}, not a saved reward")
    reward.restore(device or torch.device("cpu"))
    return reward


RewardSource = Literal["r", "shaped", "logit", "env"]
"""What RL trains on (`bench.stages.reward_env.learned_reward`): "r" the model's `reward`, r̃(s_t) for the LMDP
methods (the paper's reward); "shaped" r̃(s) + γṼ(s') − Ṽ(s) and "logit" f(s) + r̃(s) + γṼ(s') − Ṽ(s), the log
density ratio of Eq. (16), which need a `ShapedRewardModel`; "env" the env's own reward (the env-reward control)."""

NEEDS_SHAPED: frozenset[str] = frozenset({"shaped", "logit"})


@dataclass(frozen=True)
class Learned:
    """What `fit` returns: exactly one of a policy (evaluated directly) or a reward (RL is run on it), and for a
    reward, which quantity of it RL trains on; checked here, when `fit` returns, not once RL has started."""

    policy: Policy | None = None
    reward: RewardModel | None = None
    reward_source: RewardSource = "r"

    def __post_init__(self) -> None:
        if (self.policy is None) == (self.reward is None):
            raise ValueError("Learned needs exactly one of policy or reward")
        if self.reward_source not in get_args(RewardSource):
            raise ValueError(f"reward_source '{self.reward_source}' is not one of {', '.join(get_args(RewardSource))}")
        if self.policy is not None and self.reward_source != "r":
            raise ValueError(f"a policy has no reward to train on (reward_source '{self.reward_source}')")
        if self.reward is not None and not isinstance(self.reward, RewardModel):
            raise ValueError(f"{type(self.reward).__name__} is no reward model: it has no reward(obs, acts, next_obs)")
        if self.reward_source in NEEDS_SHAPED and not isinstance(self.reward, ShapedRewardModel):
            raise ValueError(f"reward_source '{self.reward_source}' needs a reward with shaped() and state_score(); "
                             f"{type(self.reward).__name__} has not")


@dataclass(frozen=True)
class Task:
    """Everything a method may use. A method reads only what its `needs` declare."""

    spec: EnvSpec
    demos: Demonstrations
    baseline: Demonstrations | None
    device: torch.device
    workdir: Path
    """A directory of the method's own for checkpoints (resumable reward learning)."""
    expert: Policy | None = None
    """The expert policy, for a method that needs "expert_policy" (an interactive oracle, as DAgger's)."""


@dataclass
class RunLog:
    """Curves (name → [(step, value)]) and the cost of learning: env steps used and wall time."""

    curves: dict[str, list[tuple[int, float]]] = field(default_factory=lambda: defaultdict(list))
    metrics: dict[str, Any] = field(default_factory=dict)
    """Scalar or per-dimension diagnostics the method computes about itself."""
    env_steps: int = 0
    started: float = field(default_factory=time.monotonic)
    wall_s: float = 0.0

    def log(self, step: int, **values: float) -> None:
        for name, value in values.items():
            self.curves[name].append((step, float(value)))

    def stop(self) -> None:
        self.wall_s = time.monotonic() - self.started

    def to_dict(self) -> dict[str, Any]:
        return {"curves": dict(self.curves), "metrics": self.metrics, "env_steps": self.env_steps, "wall_s": self.wall_s}


@dataclass(frozen=True)
class ReportInfo:
    """What the report needs to know about a method, declared by the method itself: a method added through the
    `bench.methods` entry point gets every table, figure and section a built-in of the same kind gets."""

    kind: Literal["lmdp", "reward", "policy", "control"]
    """"lmdp": learns f, r̃, Ṽ (Eqs. 12–17; reward maps, dimension lifts, AUC of f); "reward": learns a reward RL
    then trains on; "policy": returns a policy; "control": a reward it did not learn (see `control`)."""
    order: int = 100
    """Row position in the report's tables (lower first; ties by name)."""
    paper_row: str | None = None
    """The paper's Table 1 row this method reproduces (`EnvSpec.paper_scores` key), if any."""
    generators: bool = False
    """It trains generators against its discriminators: the report draws its training dynamics (Figs. 6–7)."""
    control: Literal["survival", "ceiling", "data-bound"] | None = None
    """For controls: "survival" (a constant +1, what termination alone pays), "ceiling" (the env's true reward:
    the most any learned reward can earn at the budget's RL), "data-bound" (the true reward regressed on the
    learners' own states: the most a reward learned from that data can earn)."""
    ambiguities: str = ""
    """What the paper leaves open and how the method resolves it, for the report's deviations section."""
    proposed: bool = False
    """The paper's own method: REPORT.md's reproduction section ("Does it reproduce?") is about it."""
    queries_expert: bool = False
    """It queries the expert policy while learning (DAgger): not comparable with the methods that see only the
    demonstrations, and the report marks its rows so, as it marks a control's."""
    dispersion_metric: str | None = None
    """The metric (`RunLog.metrics`, one value per state dimension) of its generators' fake std ÷ expert std,
    which the reproduction section reads where f's lift is largest."""

    @property
    def learns_reward(self) -> bool:
        return self.kind in ("lmdp", "reward")

    @property
    def diagnosed(self) -> bool:
        """Its reward is diagnosed (AUC, γ-returns, lifts, RL curves): a learned one, or the survival and data-bound
        controls'."""
        return self.learns_reward or self.control in ("survival", "data-bound")


def report_info(method: type) -> ReportInfo:
    """A method's `report` declaration, or what its `returns` implies for a method that declares none."""
    info = getattr(method, "report", None)
    if isinstance(info, ReportInfo):
        return info
    return ReportInfo("reward" if method.returns == "reward" else "policy")


class Method(Protocol):
    """A registered method. `config_cls` is a frozen dataclass whose defaults are the paper's settings."""

    name: ClassVar[str]
    needs: ClassVar[frozenset[str]]
    returns: ClassVar[str]
    """"policy" (evaluated directly) or "reward" (the harness runs RL on it)."""
    config_cls: ClassVar[type]
    description: ClassVar[str]
    report: ClassVar[ReportInfo]
    """Optional: what the report needs to know (`report_info` derives one from `returns` where it is missing)."""

    def fit(self, task: Task, cfg: Any, seed: int, log: RunLog) -> Learned: ...
