"""The report's per-run measures (bench/report/measures.py) on hand-made records: each verdict at its boundary and
on records that lack what it reads, where a wrong rule gives an answer instead of none (or crashes)."""

from __future__ import annotations

import pytest
from fakes import record

from bench.report.measures import (
    AUC,
    CONSTANT_REWARD_STD,
    CONTROL_CEILING,
    REWARD_MEASURES,
    RL_FLOOR,
    constant_reward,
    control_check,
    failure_lies_with,
    pays_the_fall,
    pays_the_ladder_fall,
    rl_paid,
    terminal_reward_per_step,
)
from bench.report.stats import Correlation

EPIC = next(m for m in REWARD_MEASURES if m.field == "epic_distance")


def _correlation(ci):
    """A ρ inside its interval (`predicts` reads the interval alone)."""
    return Correlation(rho=0.5 if ci is None else sum(ci) / 2, ci95=ci, runs=9, seeds=3)


@pytest.mark.parametrize(("measure", "ci", "predicts"), [
    (AUC, (0.1, 0.6), True), (AUC, (-0.2, 0.6), False), (AUC, (0.0, 0.6), False), (AUC, None, False),
    (EPIC, (-0.6, -0.1), True), (EPIC, (-0.6, 0.2), False), (EPIC, (-0.6, 0.0), False), (EPIC, (0.1, 0.6), False)])
def test_a_measure_predicts_the_score_only_where_its_interval_lies_wholly_on_its_own_side_of_zero(measure, ci,
                                                                                                predicts):
    """An interval that reaches 0 (or past it) predicts nothing; a distance predicts below 0. Fails if the upper end
    is read for a measure that rises with the score, or a bound of exactly 0 counts."""
    assert measure.predicts(_correlation(ci)) is predicts


def _runs(method, normalised_scores):
    """Runs whose returns are their normalised scores × 100 (expert 100, random 0)."""
    return [record(method, "Hopper-v5", seed, 100.0 * v) for seed, v in enumerate(normalised_scores)]


def test_a_control_holds_at_its_bound_and_names_the_seeds_past_it_only_where_there_are_several():
    ends = (100.0, 0.0)  # (expert, random)
    assert control_check("survival", _runs("constant", [CONTROL_CEILING]), ends).holds  # "≤ 0.15"
    assert control_check("ceiling", _runs("env-reward", [RL_FLOOR]), ends).holds  # "≥ 0.7"
    two = control_check("survival", _runs("constant", [0.05, 0.2]), ends)
    assert two.value == pytest.approx(0.125) and two.holds and two.outside == [(1, pytest.approx(0.2))]  # the mean holds, one seed does not
    one = control_check("survival", _runs("constant", [0.2]), ends)
    assert not one.holds and one.outside == []  # one seed: the mean is the seed, said once
    assert not two.on_every_seed and not one.on_every_seed
    assert not control_check("survival", _runs("constant", [0.1]), ends).on_every_seed  # holds, but one seed
    assert control_check("survival", _runs("constant", [0.1, 0.15]), ends).on_every_seed


def _tally(terminations=10, absorbing_value_sum=10.0, steps=1000, live_sum=1510.0):
    return {"steps": steps, "absorbing_steps": 0, "reward_sum_live": live_sum, "reward_sum_absorbing": 0.0,
            "terminations": terminations, "absorbing_value_sum": absorbing_value_sum}


def _rl_run(tally, bootstrapped=True, env="BipedalWalker-v3"):
    config = {"rl_hyperparams": {"gamma": 0.5}}
    if env == "BipedalWalker-v3":  # chosen by the budget there; Hopper's revised `fixed` env always bootstraps
        config["absorbing_in_rl"] = "bootstrapped" if bootstrapped else "stepped"
    cost = {"rl": {"env_steps": 1000, "wall_s": 1.0, **({"tally": tally} if tally is not None else {})}}
    return record("red", env, 0, 1.0, protocol="fixed", config=config, cost=cost)


def test_the_terminal_reward_per_step_is_read_only_where_rl_bootstrapped_falls():
    """RL's γ 0.5 (the record's, not the default 0.99): 10 falls paid 10 in all, 1 each = γ r(s_T)/(1 − γ), so
    r(s_T) = 1 per step, against (1510 − 10) / 1000 = 1.5 per live step: the fall is not what the reward asks for;
    at 1 per live step it is a tie, not paid more either; at 0.5 it is paid. None where RL did not bootstrap, fell
    nowhere, or has no tally (a rule joining these with "and" answers, or divides by zero)."""
    run = _rl_run(_tally())
    assert terminal_reward_per_step(run) == pytest.approx(1.0) and pays_the_fall(run) is False
    assert pays_the_fall(_rl_run(_tally(live_sum=1010.0))) is False
    assert pays_the_fall(_rl_run(_tally(live_sum=510.0))) is True
    assert terminal_reward_per_step(_rl_run(_tally(), env="Hopper-v5")) == pytest.approx(1.0)
    assert terminal_reward_per_step(_rl_run(_tally(), bootstrapped=False)) is None
    assert terminal_reward_per_step(_rl_run(_tally(terminations=0))) is None
    assert terminal_reward_per_step(_rl_run(None)) is None and pays_the_fall(_rl_run(None)) is None
    assert rl_paid(_rl_run(_tally(), bootstrapped=False)) == "0% (1.5 / –)"
    assert rl_paid(_rl_run(_tally())) == "0% (1.5 / –); 10 falls bootstrapped (1 each: r(s_T) 1 per step)"
    assert rl_paid(_rl_run(None)) == "–"
    stepped = {**_tally(), "absorbing_steps": 500, "reward_sum_absorbing": 100.0}
    assert rl_paid(_rl_run(stepped, bootstrapped=False)) == "50% (3 / 0.2)"
    unset = _rl_run(_tally()).model_copy(update={"config": {"absorbing_in_rl": "bootstrapped"}})
    assert terminal_reward_per_step(unset) == pytest.approx(0.01 / 0.99)  # no γ recorded: the pipeline's 0.99


def test_a_reward_that_came_out_constant_neither_pays_nor_refuses_the_fall():
    """A collapsed reward (logreg-irl's on BipedalWalker: spread 3e-7 over the diagnostic states) is paid r(s_T)
    and its live steps the same up to float rounding (the record: 7e-8 more per step at the fall; here 1e-7), which
    must not read as "pays the fall", for RL's falls or the ladder's. The same numbers with a spread above
    `CONSTANT_REWARD_STD` do pay it: a rule that ignores the collapse, or drops the fall for every reward, fails."""
    live, fall = -0.0034776, -0.0034775
    # at RL's γ 0.5 the bootstrapped value γ r(s_T)/(1 − γ) is r(s_T) itself
    tally = _tally(terminations=1, absorbing_value_sum=fall, steps=1000, live_sum=live * 1000 + fall)
    ladder = {"ladder_fall_reward": fall, "ladder_expert_live_reward": live}
    for spread, verdict in ((3e-7, None), (1e-3, True)):
        run = _rl_run(tally).model_copy(update={"diagnostics": _diagnosed(
            reward_std_expert_and_random=spread, **ladder).diagnostics})
        assert terminal_reward_per_step(run) == pytest.approx(fall)
        assert pays_the_fall(run) is verdict and pays_the_ladder_fall(run) is verdict


def test_a_reward_is_constant_below_its_spread_bound_and_a_control_never_is():
    """`constant` is +1 by design and CartPole's `env-reward` too: neither has collapsed. A learned reward with a
    spread under `CONSTANT_REWARD_STD` has; at the bound it has not. Fails if controls are not exempted, or the
    bound is inclusive."""
    def run(method, spread):
        return record(method, "Hopper-v5", 0, 1.0, diagnostics={"reward_std_expert_and_random": spread})

    assert constant_reward(run("logreg-irl", 0.0)) and not constant_reward(run("logreg-irl", CONSTANT_REWARD_STD))
    assert not constant_reward(run("constant", 0.0)) and not constant_reward(run("env-reward", 0.0))
    assert not constant_reward(record("logreg-irl", "Hopper-v5", 0, 1.0))  # no spread measured: no verdict


def test_a_run_without_rl_has_no_rl_tally_to_read():
    """bc trains no RL (`cost.rl` is None): no r(s_T), "–" for what RL was paid (a rule that reads the tally
    regardless crashes)."""
    bc = record("bc", "Hopper-v5", 0, 1.0, protocol="fixed")
    assert bc.cost.rl is None
    assert terminal_reward_per_step(bc) is None and rl_paid(bc) == "–" and pays_the_fall(bc) is None


def _diagnosed(**d):
    return record("red", "Hopper-v5", 0, 1.0, diagnostics=d)


def test_the_ladder_fall_and_the_failure_verdicts_need_both_of_their_numbers():
    assert pays_the_ladder_fall(_diagnosed(ladder_fall_reward=2.0, ladder_expert_live_reward=1.0)) is True
    assert pays_the_ladder_fall(_diagnosed(ladder_fall_reward=1.0, ladder_expert_live_reward=1.0)) is False
    assert pays_the_ladder_fall(_diagnosed(ladder_fall_reward=2.0)) is None
    assert pays_the_ladder_fall(_diagnosed(ladder_expert_live_reward=1.0)) is None
    assert failure_lies_with(_diagnosed(discounted_return_policy=5.0, discounted_return_expert=5.0)) == "reward"
    assert failure_lies_with(_diagnosed(discounted_return_policy=4.0, discounted_return_expert=5.0)) == "RL"
    assert failure_lies_with(_diagnosed(discounted_return_policy=5.0)) is None
    assert failure_lies_with(_diagnosed(discounted_return_expert=5.0)) is None


def test_a_constant_reward_fails_by_the_reward_whatever_rounding_says_of_its_returns():
    """A collapsed reward ranks nothing: the expert's γ-return above the policy's by float rounding does not make
    its failure RL's. Fails if `failure_lies_with` compares the returns of a constant reward; a reward with spread
    keeps the comparison."""
    def run(std):
        return record("logreg-irl", "BipedalWalker-v3", 1, -128.0, diagnostics=dict(
            discounted_return_policy=1.23357, discounted_return_expert=1.23361, reward_std_expert_and_random=std))

    assert failure_lies_with(run(2.3e-6)) == "reward"
    assert failure_lies_with(run(10 * CONSTANT_REWARD_STD)) == "RL"
