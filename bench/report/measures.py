"""Quantities the report derives from one record (or a few): survival paid, episodes the env ended, what RL was
paid, a collapsed reward, the controls' acceptance bounds. Shared by every section; imports no section."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from gymnasium import spec as gym_spec

from bench.core.config import config_dict
from bench.core.envs import SPECS, get_spec
from bench.core.errors import BenchError
from bench.core.protocols import protocol_of
from bench.report import stats
from bench.report.records import REFERENCE_ROWS, env_order, method_info
from bench.run.record import RunRecord

UPRIGHT_SHARE = 0.5
"""A ceiling policy healthy on less than this share of the steps the expert is healthy on moves like no expert."""


CONTROL_CEILING = 0.15
"""The most the survival control may score, normalised, under a protocol where survival pays nothing."""


RL_FLOOR = 0.7
"""The least the RL-budget ceiling (RL on the true reward) must score, normalised, under `fixed`: the RL learns the
task at this budget, so a learned reward's score is not capped by the RL."""


@dataclass(frozen=True)
class ControlCheck:
    """A control's normalised score on one env against its acceptance bound: the bound is on the mean over seeds;
    the seeds past it are named, so that a mean that holds cannot hide one."""

    value: float
    holds: bool
    outside: list[tuple[int, float]]
    """(seed, normalised score) of each seed past the bound, where there are several seeds."""
    seeds: int

    @property
    def on_every_seed(self) -> bool:
        """Holds on the mean and on each of several seeds (one seed's mean is that seed: nothing more to say)."""
        return self.holds and self.seeds > 1 and not self.outside


def control_check(kind: Literal["survival", "ceiling"], runs: list[RunRecord], ends: tuple[float, float]
                  ) -> ControlCheck:
    """The survival control must stay at or below `CONTROL_CEILING`, the ceiling reach `RL_FLOOR` (normalised
    against the env's (expert, random) means `ends`)."""
    from bench.report.stats import normalise

    def holds(v: float) -> bool:
        return v <= CONTROL_CEILING if kind == "survival" else v >= RL_FLOOR

    value = normalise(float(np.mean([r.score for r in runs])), ends)
    seeds = [(r.seed, normalise(r.score, ends)) for r in sorted(runs, key=lambda r: r.seed)]
    return ControlCheck(value, holds(value), [(s, v) for s, v in seeds if len(seeds) > 1 and not holds(v)],
                        len(seeds))


def beyond_survival(record: RunRecord) -> float | None:
    """Mean over evaluation episodes of return − the healthy bonus it paid: the bonus the evaluation summed where
    the record has it (either protocol), else healthy_reward × steps paid the bonus (under `paper`: every step but
    the one that ended the episode); None where the env has no such bonus, or under `fixed` without the sum (the
    bonus is then paid only on healthy steps, which the length does not count)."""
    bonus = healthy_reward(record.env)
    if bonus is None or (record.eval.survival_paid is None and protocol_of(record.protocol).fixed_horizon):
        return None
    return float(np.mean(record.eval.returns)) - bonus * upright_steps(record)


def upright_steps(record: RunRecord) -> float:
    """Mean number of evaluation steps the healthy bonus was paid on: the bonus summed ÷ its size where the record
    has the sum, else (under `paper`) every step but the one that ended the episode."""
    ev = record.eval
    if ev.survival_paid is not None:
        return float(np.mean(ev.survival_paid)) / healthy_reward(record.env)
    return float(np.mean(np.array(ev.lengths) - terminated_flags(record)))


def healthy_reward(env: str) -> float | None:
    return SPECS[env].healthy_reward if env in SPECS else None


def terminated_fraction(record: RunRecord) -> float:
    """Share of the evaluation episodes the env ended (fell, left the track) rather than its time limit."""
    return float(np.mean(terminated_flags(record)))


def terminated_flags(record: RunRecord) -> np.ndarray:
    """Per evaluation episode: did the env end it (rather than its time limit)? Read from the record's flags, or for
    runs recorded before they were logged, from lengths short of the time limit."""
    ev = record.eval
    if ev.terminated is not None:
        return np.array(ev.terminated, dtype=bool)
    return np.array(ev.lengths) < gym_spec(record.env).max_episode_steps


def policy_ended(recs: list[RunRecord]) -> str:
    """"terminated share (mean episode length)" of the runs' evaluation episodes, means over the runs: on an env
    that ends episodes early the length says how much of a score is survival. Where episodes absorb (`fixed`
    BipedalWalker) the share of their steps spent absorbing follows: how soon the policy fell."""
    share = np.mean([terminated_fraction(r) for r in recs])
    absorbed = [np.sum(r.eval.absorbing_steps) / np.sum(r.eval.lengths) for r in recs
                if r.eval.absorbing_steps is not None]
    tail = f", {np.mean(absorbed):.0%} absorbing" if absorbed and np.mean(absorbed) > 0 else ""
    return f"{share:.0%} ({mean_length(recs):.0f}{tail})"


def rl_paid(record: RunRecord) -> str:
    """"absorbing share of RL's training steps (mean reward RL was given per live step, the
    bootstrapped values left out / per absorbing step)": a learner
    that spends most of its samples absorbing, at a reward that does not vary there, gets little signal. Where the
    absorbing state is bootstrapped instead (`rl_bootstrapped`), the falls, the mean value paid at each and the
    terminal state's reward per step it stands for: a reward that pays r(s_T) above the live reward makes RL fall."""
    tally = record.cost.rl.tally if record.cost.rl is not None else None
    if tally is None:
        return "–"
    absorbing = f"{tally.reward_mean_absorbing:.3g}" if tally.absorbing_steps else "–"
    out = f"{tally.absorbing_share:.0%} ({tally.reward_mean_live:.3g} / {absorbing})"
    if rl_bootstrapped(record) and tally.terminations is not None:
        out += f"; {tally.terminations:,} falls bootstrapped"
        if (per_step := terminal_reward_per_step(record)) is not None:
            out += f" ({tally.absorbing_value_sum / tally.terminations:.3g} each: r(s_T) {per_step:.3g} per step)"
    return out


def terminal_reward_per_step(record: RunRecord) -> float | None:
    """The mean reward per step of the terminal states RL fell into, r(s_T), where its RL bootstrapped them: each
    fall was paid γ·r(s_T)/(1 − γ) (RL's γ), so r(s_T) is the number to set beside the live reward per step. None
    where RL bootstrapped nothing or the record's tally predates the falls."""
    tally = record.cost.rl.tally if record.cost.rl is not None else None
    if tally is None or not rl_bootstrapped(record) or not tally.terminations or tally.absorbing_value_sum is None:
        return None
    gamma = record.config.get("rl_hyperparams", {}).get("gamma", 0.99)  # the pipeline's default
    return tally.absorbing_value_sum / tally.terminations * (1 - gamma) / gamma


def pays_the_fall(record: RunRecord) -> bool | None:
    """The learned reward pays RL's terminal states more per step than RL's live steps (`terminal_reward_per_step`
    above `RLSteps.reward_mean_live`): staying absorbed beats going on at what RL earned, so falling is what the
    reward asks for. None where RL bootstrapped no fall, and for a reward that came out constant
    (`constant_reward`): it makes a fall worth exactly what living is, and its r(s_T) and live reward differ only
    by float rounding."""
    per_step = terminal_reward_per_step(record)
    if per_step is None or constant_reward(record):
        return None
    return per_step > record.cost.rl.tally.reward_mean_live


def pays_the_ladder_fall(record: RunRecord) -> bool | None:
    """The RL-free view of `pays_the_fall`: the learned reward pays the policy ladder's terminal states more per
    step than the ladder's expert its live steps (`diagnostics.fall_diagnostics`). None where no ladder episode
    fell, the record predates the measure, or the reward came out constant (as in `pays_the_fall`)."""
    d = record.diagnostics
    if d.ladder_fall_reward is None or d.ladder_expert_live_reward is None or constant_reward(record):
        return None
    return d.ladder_fall_reward > d.ladder_expert_live_reward


def rl_bootstrapped(record: RunRecord) -> bool:
    """Its RL bootstrapped the absorbing state at each termination: a budget's `absorbing_in_rl` where its key has
    one, else the revised `fixed` env of Hopper and Walker2d (`fixed_env` in the key)."""
    chosen = record.config.get("absorbing_in_rl")
    return chosen == "bootstrapped" if chosen else bool(record.config.get("fixed_env"))


def mean_length(recs: list[RunRecord]) -> float:
    """Mean evaluation-episode length, a mean over the runs of each run's mean."""
    return float(np.mean([np.mean(r.eval.lengths) for r in recs]))


CONSTANT_REWARD_STD = 1e-5
"""A learned reward whose std over the diagnostic states is below this is constant: what varies is float rounding
or weight decay's residue (LogReg-IRL on BipedalWalker-v3, seeds 0-2: 2.3e-7 to 6.7e-7), where the smallest learned
reward that ranks states here varies by 3e-4."""


def constant_reward(record: RunRecord) -> bool:
    """A learned reward with no spread over the diagnostic states (the controls excepted: `constant` is one by
    design, `env-reward` is CartPole's +1): a network that collapsed to its output bias."""
    std = record.diagnostics.reward_std_expert_and_random
    info = method_info(record.method)
    return (info is None or info.control is None) and std is not None and std < CONSTANT_REWARD_STD


def spec_noise_std(env: str) -> float | None:
    """The one Normal σ of an env's SOLO-IRL noise spec (paper App. B.1), or None where dims differ (BipedalWalker's
    Table 5): where a grid run of the swept method sits on Fig. 8's x axis."""
    from bench.core.envs import NormalNoise

    try:
        dims = get_spec(env).noise.dims
    except BenchError:  # an env this installation cannot build: no default point
        return None
    stds = {d.std for d in dims if isinstance(d, NormalNoise)}
    return stds.pop() if len(stds) == 1 and all(isinstance(d, NormalNoise) for d in dims) else None


def config_changes(record: RunRecord) -> str:
    """The method-config fields a run set away from its method's defaults (what an ablation changed)."""
    from methods import available

    cls = available().get(record.method)
    cfg = record.config.get("method", {})
    if cls is None:
        return "–"
    default = config_dict(cls.config_cls())
    changed = [f"{k}={v}" for k, v in sorted(cfg.items()) if (list(d) if isinstance(d := default.get(k), tuple)
                                                                else d) != v]
    return ", ".join(changed) or "defaults"


@dataclass(frozen=True)
class RewardMeasure:
    """A measure of a learned reward computed without RL (a `Diagnostics` field), and the sign of ρ(measure, score)
    where it predicts RL's score: +1 for a measure that is higher for a better reward, −1 for a distance."""

    field: str
    label: str
    sign: int

    def predicts(self, c: stats.Correlation) -> bool:
        """`stats.RANKS_RULE` read on the measure's own side: the seed-resampled interval entirely beyond 0."""
        return c.ci95 is not None and (c.ci95[0] > 0 if self.sign > 0 else c.ci95[1] < 0)


AUC = RewardMeasure("auc_reward_expert_vs_random", "AUC", +1)
REWARD_MEASURES = (AUC, RewardMeasure("ladder_tau", "ladder τ", +1), RewardMeasure("epic_distance", "EPIC distance", -1))
"""The measures whose rank correlation with the score the report gives: the AUC of held-out expert vs random
states, Kendall's τ of the policy ladder, the EPIC distance to the true reward (0: the true reward)."""


def correlation_text(c: stats.Correlation) -> str:
    """ρ, its seed-resampled interval ("[–]" where there is none) and what it rests on."""
    ci = f"[{c.ci95[0]:.2f}, {c.ci95[1]:.2f}]" if c.ci95 is not None else "[–]"
    return f"{c.rho:.2f} {ci} ({c.runs} runs, {c.seeds} seed{'s' if c.seeds > 1 else ''})"


FAILED_BELOW = 0.5
"""A run on a learned reward scoring below this, normalised (halfway from random to the expert), has failed; Findings
says where each failure lies (`failure_lies_with`)."""


def failure_lies_with(record: RunRecord) -> Literal["reward", "RL"] | None:
    """Where a failed run's failure lies, read from the learned reward's own γ-returns (RL's γ): "reward" where the
    trained policy's evaluation episodes earn at least the held-out expert episodes' (the reward ranks what RL found
    at or above the expert, though its true score is far below: the reward orders them wrongly), "RL" where they
    earn less (the reward ranks the expert above the policy and RL did not get there). None where the record lacks
    either γ-return (made before the policy's was logged). A reward that came out constant (`constant_reward`) ranks
    no policy above another, so the failure is the reward's, whichever way float rounding orders its γ-returns
    (LogReg-IRL on BipedalWalker-v3 seed 1: 1.23357 against the expert's 1.23361)."""
    d = record.diagnostics
    if d.discounted_return_policy is None or d.discounted_return_expert is None:
        return None
    if constant_reward(record):
        return "reward"
    return "reward" if d.discounted_return_policy >= d.discounted_return_expert else "RL"


def reward_rank_correlation(recs: list[RunRecord], measure: RewardMeasure = AUC) -> stats.RankCorrelation | None:
    """ρ(measure, normalised score) over the reward-learning methods' runs (the reference rows normalise them)."""
    return stats.auc_score_rank_correlation([r for r in recs if r.method in REFERENCE_ROWS
                                             or ((i := method_info(r.method)) is not None and i.learns_reward)],
                                            measure=measure.field)


FAILURES_TITLE = "Where learned rewards fail"
"""The heading of each part's table of `failed_runs` (Findings links to it)."""


def learned_reward_scores(recs: list[RunRecord]) -> list[tuple[RunRecord, float]]:
    """The scored runs on a learned reward (controls and policy learners left out), on envs with reference rows,
    each with its normalised score."""
    ends, _ = stats.reference_scores(recs)
    return [(r, stats.normalise(r.score, ends[r.env])) for r in recs if r.eval is not None and r.env in ends
            and (i := method_info(r.method)) is not None and i.learns_reward and i.control is None]


@dataclass(frozen=True)
class FailedRun:
    """A run on a learned reward scoring below `FAILED_BELOW`, and where its failure lies: `lies_with`
    (`failure_lies_with`); for a failure by the reward, whether the reward came out constant, whether it pays RL's
    falls (`pays_the_fall`, None where unmeasured) and, where it does, the policy ladder's too
    (`pays_the_ladder_fall`, None where unmeasured)."""

    record: RunRecord
    lies_with: Literal["reward", "RL"] | None
    constant: bool = False
    pays_fall: bool | None = None
    pays_ladder_fall: bool | None = None


def failed_runs(recs: list[RunRecord]) -> list[FailedRun]:
    out = []
    for r, score in learned_reward_scores(recs):
        if score >= FAILED_BELOW:
            continue
        lies_with = failure_lies_with(r)
        if lies_with != "reward":
            out.append(FailedRun(r, lies_with))
            continue
        pays = pays_the_fall(r)
        out.append(FailedRun(r, lies_with, constant_reward(r), pays, pays_the_ladder_fall(r) if pays else None))
    return out


@dataclass(frozen=True)
class MeasureVerdict:
    """On one env: each measure's ρ with the score, the one that predicts it best (`RewardMeasure.predicts`, the
    largest ρ on its own side; None where none does) and those tied with it (a ρ that prints the same)."""

    env: str
    measured: dict[RewardMeasure, stats.Correlation]
    best: RewardMeasure | None
    tied: list[RewardMeasure]

    @property
    def undecided(self) -> bool:
        return all(c.ci95 is None for c in self.measured.values())


def measure_verdicts(recs: list[RunRecord]) -> list[MeasureVerdict]:
    """Per env, which measure of a reward computed without RL predicts the score; empty where no measure but the
    AUC has a ρ on any env (the AUC alone is `reward_rank_correlation`'s)."""
    by_measure = {m: c.by_env for m in REWARD_MEASURES if (c := reward_rank_correlation(recs, m)) is not None}
    if not any(m is not AUC and by_env for m, by_env in by_measure.items()):
        return []
    present = {e for by_env in by_measure.values() for e in by_env}
    out = []
    for e in env_order(present):
        measured = {m: by_env[e] for m, by_env in by_measure.items() if e in by_env}
        found = [m for m, c in measured.items() if m.predicts(c)]
        best = max(found, key=lambda m: m.sign * measured[m].rho) if found else None
        # a ρ that prints as the best's is not beaten by it: such measures are tied, not beside it
        printed = {m: round(m.sign * measured[m].rho, 2) for m in found}
        tied = [m for m in found if m is not best and printed[m] == printed[best]]
        out.append(MeasureVerdict(e, measured, best, tied))
    return out


def measure_sentence(verdicts: list[MeasureVerdict], brief: bool = False) -> str:
    """The verdicts as one sentence: each env's predicting measure with its ρ (`brief`: the point only; else with
    its interval and the other measures beside it)."""
    def text(c: stats.Correlation) -> str:
        return f"{c.rho:.2f}" if brief else correlation_text(c)

    parts = []
    for v in verdicts:
        each = ", ".join(f"{m.label} {text(c)}" for m, c in v.measured.items() if m is not v.best and m not in v.tied)
        if v.best:
            parts.append(f"{v.env} **{v.best.label}** {text(v.measured[v.best])}"
                         + "".join(f", tied with **{m.label}** {text(v.measured[m])}" for m in v.tied)
                         + (f", beside {each}" if each and not brief else ""))
        elif v.undecided:
            parts.append(f"{v.env} undecided (no seed-resampled interval yet)" + (f": {each}" if not brief else ""))
        else:
            parts.append(f"{v.env} none" + (f": {each}" if not brief else ""))
    return "; ".join(parts)
