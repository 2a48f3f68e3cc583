"""The method interface: what a method is given (`Task`), what it returns (`Learned`), what it logs (`RunLog`).

A method is one class in one file under methods/, registered with `@register`. It never imports the runner,
the store or the report.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal, Protocol, runtime_checkable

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
}


@runtime_checkable
class RewardModel(Protocol):
    """A learned reward, evaluated in batches: obs (n, |S|), acts (n,) or (n, |A|), next_obs (n, |S|) → (n,).

    State-only rewards ignore `acts`."""

    def reward(self, obs: np.ndarray, acts: np.ndarray, next_obs: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class Learned:
    """What `fit` returns: exactly one of a policy (evaluated directly) or a reward (RL is run on it)."""

    policy: Policy | None = None
    reward: RewardModel | None = None
    reward_source: str = "r"
    """Which quantity of the reward model RL trains on (see `bench.stages.rl.learned_reward`)."""

    def __post_init__(self) -> None:
        if (self.policy is None) == (self.reward is None):
            raise ValueError("Learned needs exactly one of policy or reward")


@dataclass(frozen=True)
class Task:
    """Everything a method may use. A method reads only what its `needs` declare."""

    spec: EnvSpec
    demos: Demonstrations
    baseline: Demonstrations | None
    device: torch.device
    workdir: Path
    """A directory of the method's own for checkpoints (resumable reward learning)."""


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
    control: Literal["survival", "ceiling"] | None = None
    """For controls: "survival" (a constant +1, what termination alone pays), "ceiling" (the env's true reward:
    the most any learned reward can earn at the budget's RL)."""
    ambiguities: str = ""
    """What the paper leaves open and how the method resolves it, for the report's deviations section."""

    @property
    def learns_reward(self) -> bool:
        return self.kind in ("lmdp", "reward")

    @property
    def diagnosed(self) -> bool:
        """Its reward is diagnosed (AUC, γ-returns, lifts, RL curves): a learned one, or the survival control's."""
        return self.learns_reward or self.control == "survival"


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
