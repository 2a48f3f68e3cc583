"""The run record (`record.json`), typed: what a finished run learned, scored and cost, and who ran it.

The pipeline builds one `RunRecord` per run and writes it last (the run counts as finished only then); the report,
the CLI and the runner read it by attribute, so a renamed field fails loudly where it is read, not as a "–" in a
report cell. On disk it is the JSON it always was: `RunRecord.load` reads every record committed since the
harness began (fields logged later are optional and None in older records) and rejects a field it does not
know, except among the diagnostics, where a method's own metrics (`RunLog.metrics`) are kept under their names."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from bench.core.errors import BenchError
from bench.core.store import RECORD, read_json, write_json
from bench.stages.evaluate import EvalResult


class _Part(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Evaluation(_Part):
    """The true return of each evaluation episode (deterministic actions, seeds from `first_seed` on)."""

    mean: float
    std: float
    n_episodes: int
    returns: list[float]
    lengths: list[int]
    terminated: list[bool] | None = None
    """Per episode: the env ended it (a fall, the cart off the track) rather than its time limit."""
    learned_returns: list[float] | None = None
    """Per episode: Σ γ^t r̃_t under the learned reward RL trained on (runs with such a reward)."""
    survival_paid: list[float] | None = None
    """Per episode: the healthy bonus inside its return (Hopper, Walker2d; records from before it was kept: None)."""
    absorbing_steps: list[int] | None = None
    """Per episode: steps in an absorbing state (`bench.core.rollout.absorbing`; under `fixed`, BipedalWalker after
    its fall or the track's end); records from before it was kept: None."""
    first_seed: int

    @classmethod
    def of(cls, result: EvalResult) -> Evaluation:
        return cls.model_validate(result.to_dict())


class StageCost(_Part):
    env_steps: int
    wall_s: float


class RLSteps(_Part):
    """RL's training steps, those in an absorbing state, and the reward RL was given on each kind
    (`bench.stages.reward_env.StepTally`)."""

    steps: int
    """Steps tallied: all of RL's, unless a killed attempt's checkpoint predates the tally (then those since)."""
    absorbing_steps: int
    reward_sum_live: float
    reward_sum_absorbing: float
    terminations: int | None = None
    """Episodes the env ended itself; where the absorbing value is bootstrapped (`EnvSpec.bootstraps_absorbing`)
    each is one absorbing tail RL never stepped through. None in records from before it was kept."""
    absorbing_value_sum: float | None = None
    """The bootstrapped absorbing values RL was paid, inside `reward_sum_live` (0 where none is bootstrapped)."""

    @property
    def absorbing_share(self) -> float:
        return self.absorbing_steps / self.steps if self.steps else float("nan")

    @property
    def reward_mean_live(self) -> float:
        """Per live step, the bootstrapped absorbing values left out: they pay for tails RL never stepped through,
        and at ~r(s_T)/(1 - γ) each they would swamp the per-step mean (a constant +1 would read ~8 on Hopper)."""
        live = self.steps - self.absorbing_steps
        paid = self.reward_sum_live - (self.absorbing_value_sum or 0.0)
        return paid / live if live else float("nan")

    @property
    def reward_mean_absorbing(self) -> float:
        return self.reward_sum_absorbing / self.absorbing_steps if self.absorbing_steps else float("nan")


class RLCost(StageCost):
    reward_source: str | None = None
    """What RL trained on (`methods.base.RewardSource`)."""
    resumed_at_step: int | None = None
    replay_buffer_refilled_at: list[int] | None = None
    resumed_inexactly_at: list[int] | None = None
    """Env steps at which a resume could not put the envs and RNGs back (`bench.core.snapshot`: Box2D, or a
    checkpoint older than envs.pkl) and restarted every env from a reset: from there the run is not the uninterrupted
    run of its seed. [] where every resume was exact or none happened; None for runs made before it was logged."""
    tally: RLSteps | None = None
    """None for runs made before it was logged, and where no RL ran on a reward (a method that learns a policy)."""


class EvalCost(_Part):
    wall_s: float


class Cost(_Part):
    reward_or_policy_learning: StageCost | None = None
    """None for the Expert and Random rows, which learn nothing."""
    rl: RLCost | None = None
    eval: EvalCost | None = None

    @property
    def wall_s(self) -> float:
        """Every stage's wall, every attempt's (a resumed stage counts from its first attempt)."""
        return sum(stage.wall_s for stage in (self.reward_or_policy_learning, self.rl, self.eval) if stage is not None)


class DemoSummary(_Part):
    """The demonstrations a run learned from (`bench.core.demos.summary`), by path under the results dir."""

    source: str
    episodes: int
    transitions: int
    length_mean: float
    return_mean: float
    return_std: float


class Diagnostics(BaseModel):
    """The learned reward's diagnostics (`bench.stages.diagnostics.reward_diagnostics`, AUCs against held-out
    expert and random-policy states) and the discounted learned return of the trained policy's episodes; None
    where a run made before a diagnostic existed, or a method without the network, has none. A method's own
    metrics are extra fields under their own names (`metric`)."""

    model_config = ConfigDict(extra="allow", frozen=True)

    auc_reward_expert_vs_random: float | None = None
    auc_f_expert_vs_random: float | None = None
    """SOLO-IRL and LogReg-IRL: the AUC of the stage-1 discriminator's logit f alone."""
    mean_reward_expert: float | None = None
    mean_reward_random: float | None = None
    reward_std_expert_and_random: float | None = None
    f_std_expert_and_random: float | None = None
    reward_lift_by_dim: list[float] | None = None
    f_lift_by_dim: list[float] | None = None
    pearson_true_reward: float | None = None
    spearman_true_reward: float | None = None
    spearman_reward_distance: float | None = None
    gamma: float | None = None
    discounted_return_expert: float | None = None
    discounted_return_random: float | None = None
    discounted_return_policy: float | None = None
    ladder_true_return: list[float] | None = None
    """Per rung of the policy ladder (`bench.stages.diagnostics.LADDER`): the mean true return of its episodes."""
    ladder_learned_return: list[float] | None = None
    ladder_discounted_return: list[float] | None = None
    ladder_tau: float | None = None
    """Kendall's τ of the rungs' learned-reward returns with their true returns (undiscounted; `_discounted`: at RL's
    γ)."""
    ladder_tau_discounted: float | None = None
    ladder_falls: int | None = None
    """How many ladder episodes fell into an absorbing state (`bench.stages.diagnostics.fall_diagnostics`; 0 where
    none can); None for records made before it was logged. `bench backfill` adds the three to those whose reward is
    stored, from that reward (their τ and EPIC, and `ladder_from`, stay as they were)."""
    ladder_fall_reward: float | None = None
    """The learned reward of the ladder's terminal states at their first absorbing step, r(s_T), mean over falls."""
    ladder_expert_live_reward: float | None = None
    """The learned reward per live step of the ladder's expert rung, to set beside `ladder_fall_reward`."""
    epic_distance: float | None = None
    """EPIC distance (Gleave et al. 2021) to the true reward over the ladder's transitions; None where undefined
    (a canonical reward constant there, e.g. CartPole's true reward under `paper`)."""
    epic_true_reward_exact: bool | None = None
    """Whether the true reward EPIC compared with is the env's own (`bench.core.true_rewards`), or the closest
    function of the observation."""
    epic_true_reward_pearson: float | None = None
    """That function's Pearson correlation with the env's recorded rewards on the ladder's transitions."""
    ladder_from: str | None = None
    """Where `bench backfill` added the ladder after the run: the stored reward it read (reward.pt, or the half-
    precision reward-fp16.pt); None where the run computed it."""

    def metric(self, name: str) -> Any:
        """A method's own metric (e.g. SOLO-IRL's `fake_std_over_expert_std_stage1`), None where not logged."""
        return (self.model_extra or {}).get(name)


class Sweep(_Part):
    param: str
    value: float


class Attempt(_Part):
    """One attempt at a run (`bench.core.store.attempt`): a killed run's rerun is another."""

    git_commit: str | None = None
    """None where the code did not run from a git checkout (an installed copy: `versions` names it)."""
    git_dirty: bool | None = None
    started_at: str
    protocol: str | None = None
    cpu: str | None = None
    """The machine (`bench.core.store.cpu_name`); None for attempts made before it was logged."""


class RunRecord(_Part):
    """One finished run: a method (or the Expert/Random row) on one env, one seed, one budget and protocol."""

    method: str
    env: str
    seed: int
    budget: str
    protocol: str = "paper"
    """Records made before the protocol was an axis ran under `paper`."""
    stages: Literal["all", "reward", "rl"] = "all"
    """"reward": reward learning and its diagnostics only (an ablation; no RL, no evaluation, never in Table 1);
    "rl": RL and evaluation on the reward another run learned (`reward_from`; never in Table 1)."""
    reward_from: str | None = None
    """A "rl" run: the run directory (under the results dir) whose saved reward it trained on."""
    config: dict[str, Any]
    """The run key's data with the method's full config: the directory's hash is computed from it as written,
    so it stays as the run wrote it (`keys.plan_job` builds it)."""
    expert: str | None = None
    demos: DemoSummary
    needs: list[str] | None = None
    baseline_source: str | None = None
    sweep: Sweep | None = None
    eval: Evaluation | None = None
    """None only for a reward-only run."""
    diagnostics: Diagnostics = Diagnostics()
    cost: Cost
    command: list[str]
    versions: dict[str, str]
    git_commit: str | None = None
    """The commit of the attempt that finished the run; None where it did not run from a git checkout."""
    git_dirty: bool | None = None
    """Any attempt ran from a tree with uncommitted changes; None where none did but some attempt's tree is not
    known (outside a git checkout), and for records made before it was logged."""
    attempts: list[Attempt] = []
    finished_at: str | None = None
    dir: Path | None = Field(default=None, exclude=True)
    """The run directory it was read from (not written)."""

    @property
    def reward_only(self) -> bool:
        return self.stages == "reward"

    @property
    def machines(self) -> list[str]:
        """The kinds of CPU its attempts ran on, where recorded (`Attempt.cpu`): a seed reproduces a run bit for bit
        on one kind, not across kinds."""
        return sorted({a.cpu for a in self.attempts if a.cpu is not None})

    @property
    def on_saved_reward(self) -> bool:
        return self.stages == "rl"

    @property
    def stage1_only(self) -> bool:
        """A run that stopped after stage 1 (`epochs_stage2 = 0`: an ablation that asks only for f's AUC): its r̃ is
        untrained and its AUC means nothing."""
        method = self.config.get("method")
        return isinstance(method, dict) and method.get("epochs_stage2") == 0

    @property
    def score(self) -> float:
        """The mean true return over the evaluation episodes (Table 1's number)."""
        if self.eval is None:
            raise ValueError(f"{self.dir}: a reward-only run has no score")
        return self.eval.mean

    @property
    def sweep_point(self) -> tuple[str | None, float | None]:
        return (self.sweep.param, self.sweep.value) if self.sweep else (None, None)

    @classmethod
    def load(cls, run_dir: Path) -> RunRecord:
        """Read `run_dir/record.json`; a record missing a field, or with one nobody reads, raises ValueError."""
        data = read_json(run_dir / RECORD)
        if data.get("stages", "all") == "all" and "eval" not in data:
            raise ValueError("a run record without an evaluation")
        return cls.model_validate({**data, "dir": run_dir})

    def write(self, run_dir: Path) -> None:
        """Refuses a score that is not a number (a policy whose actions went NaN): no such record is ever
        written, so no table averages one in."""
        if self.eval is not None and not np.isfinite([self.eval.mean, *self.eval.returns]).all():
            raise BenchError(f"{run_dir}: the evaluation's returns are not all finite (NaN or inf: the policy's "
                             "actions or the env's states left the numbers); no record written")
        write_json(run_dir / RECORD, self.to_json())

    def to_json(self) -> dict[str, Any]:
        return self.model_dump(mode="json")
