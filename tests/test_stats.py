"""Statistics of the report: normalisation, rliable's aggregates and bootstrap CIs against a direct numpy
computation, performance profiles, and the cost table."""

from __future__ import annotations

import numpy as np
import pytest
from fakes import record
from hypothesis import given, settings
from hypothesis import strategies as st

from bench.report.sections.cost import cost_table
from bench.report.stats import aggregates, normalise, normalised, performance_profiles, reference_scores
from bench.run.record import Sweep

finite = st.floats(-1e4, 1e4, allow_nan=False, allow_subnormal=False)  # bench flushes denormals to zero


@given(expert=finite, random=finite, score=finite)
def test_normalisation_maps_expert_to_one_and_random_to_zero(expert, random, score):
    if expert - random < 1e-3:
        return
    ends = (expert, random)
    assert normalise(expert, ends) == pytest.approx(1.0)
    assert normalise(random, ends) == pytest.approx(0.0, abs=1e-9)
    mid = normalise((expert + random) / 2, ends)
    assert mid == pytest.approx(0.5)
    assert (normalise(score, ends) > 1) == (score > expert) or abs(score - expert) < 1e-6


def _rec(m, env, seed, mean):
    return record(m, env, seed, mean)


def test_reference_scores_refuse_an_expert_no_better_than_random():
    recs = [_rec("expert", "A", 0, 17.0), _rec("random", "A", 0, 19.67), _rec("expert", "B", 0, 10.0),
            _rec("random", "B", 0, 0.0), _rec("x", "A", 0, 5.0), _rec("x", "B", 0, 5.0)]
    ends, unusable = reference_scores(recs)
    assert ends == {"B": (10.0, 0.0)} and "expert 17.00 ≤ random 19.67" in unusable["A"]
    scores, covered = normalised(recs)
    assert covered == {"x": ["B"]} and scores["x"].tolist() == [[0.5]]  # A gives no number at all


def test_reference_scores_need_both_rows_and_an_expert_above_random():
    recs = [_rec("expert", "A", 0, 5.0), _rec("random", "B", 0, 1.0),  # first in order: neither ends the loop
            _rec("expert", "C", 0, 10.0), _rec("random", "C", 0, 2.0),
            _rec("expert", "D", 0, 5.0), _rec("random", "D", 0, 5.0)]  # a tie is no better either
    ends, unusable = reference_scores(recs)
    assert ends == {"C": (10.0, 2.0)}
    assert unusable == {"A": "no expert or no random row", "B": "no expert or no random row",
                        "D": "expert 5.00 ≤ random 5.00"}


def test_normalised_leaves_out_methods_without_a_usable_env_or_a_common_seed_and_keeps_the_rest():
    recs = [_rec("expert", "B", 0, 10.0), _rec("random", "B", 0, 0.0), _rec("expert", "C", 0, 4.0),
            _rec("random", "C", 0, 2.0), _rec("expert", "U", 0, 1.0),  # U: no random row
            _rec("a0", "U", 0, 1.0),  # ran only where nothing normalises
            _rec("a1", "B", 0, 5.0), _rec("a1", "C", 1, 3.0),  # no seed ran on both of its envs
            _rec("b", "B", 0, 5.0), _rec("b", "C", 0, 3.0)]
    scores, covered = normalised(recs)
    assert covered == {"b": ["B", "C"]} and scores["b"].tolist() == [[0.5, 0.5]]


def test_aggregates_are_reproducible_from_their_seed_with_the_documented_defaults():
    # enough distinct values that the bootstrap's percentiles move with every resample
    scores = {"m": np.random.default_rng(3).normal(size=(10, 2))}
    first = aggregates(scores)
    assert aggregates(scores) == first  # the report's numbers do not change between builds
    assert aggregates(scores, reps=2000, seed=0) == first  # the report says "2000 resamples"
    assert aggregates(scores, reps=2001, seed=0) != first
    assert aggregates(scores, reps=200, seed=1) != aggregates(scores, reps=200, seed=2)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-10, 10, allow_nan=False, allow_subnormal=False), min_size=8, max_size=8))
def test_iqm_is_the_mean_of_the_middle_half(values):
    scores = {"m": np.array(values).reshape(4, 2)}
    agg = aggregates(scores, reps=20)
    middle = np.sort(values)[2:6]
    assert agg["m"]["iqm"][0] == pytest.approx(middle.mean(), abs=1e-9)
    assert agg["m"]["mean"][0] == pytest.approx(np.mean(values), abs=1e-9)


def test_bootstrap_cis_match_a_direct_stratified_bootstrap():
    rng = np.random.default_rng(0)
    scores = {"m": rng.normal([0.2, 0.8], [0.1, 0.3], size=(6, 2))}
    agg = aggregates(scores, reps=4000, seed=1)
    # Direct: resample the runs (rows) of each env (column) independently, 95% percentile interval.
    x = scores["m"]
    boot = np.empty((4000, 2))
    for b in range(4000):
        sample = np.stack([x[rng.integers(0, 6, 6), j] for j in range(2)], axis=1)
        flat = np.sort(sample.ravel())
        boot[b] = sample.mean(), flat[3:9].mean()  # 12 values: IQM is the mean of the middle 6
    for k, name in enumerate(("mean", "iqm")):
        low, high = np.percentile(boot[:, k], [2.5, 97.5])
        point, ci_low, ci_high = agg["m"][name]
        assert ci_low < point < ci_high
        width = high - low
        assert ci_low == pytest.approx(low, abs=0.1 * width) and ci_high == pytest.approx(high, abs=0.1 * width)


def test_performance_profile_is_the_share_of_runs_above_tau():
    scores = {"m": np.array([[0.0, 0.5], [1.0, 1.5]])}
    taus = np.array([-1.0, 0.25, 0.75, 1.25, 2.0])
    profiles, bands = performance_profiles(scores, taus)
    assert profiles["m"].tolist() == [1.0, 0.75, 0.5, 0.25, 0.0]
    low, high = bands["m"]
    assert (low <= profiles["m"]).all() and (profiles["m"] <= high).all()
    assert low[0] == high[0] == 1.0 and low[-1] == high[-1] == 0.0  # every resample is above τ = −1, none above 2


def test_cost_table_averages_each_methods_cost_per_env():
    def rec(seed, learn_steps, learn_s, rl_steps, rl_s):
        return record("solo-irl", "CartPole-v1", seed, 1.0,
                      cost={"reward_or_policy_learning": {"env_steps": learn_steps, "wall_s": learn_s},
                            "rl": {"env_steps": rl_steps, "wall_s": rl_s}})

    recs = [rec(0, 0, 100.0, 1000, 10.0), rec(1, 0, 300.0, 3000, 30.0),
            record("expert", "CartPole-v1", 0, 500.0, cost={"eval": {"wall_s": 1.0}})]
    table = cost_table(recs, "quick")
    assert "| solo-irl | CartPole-v1 | 0 | 200 | 2,000 | 20 |" in table
    assert "expert" not in table.split("\n\n")[0]  # the reference rows learn nothing


def test_cost_total_sums_every_stage_of_every_record_reference_rows_included():
    def rec(m, seed, learn_s, rl_s, eval_s):
        return record(m, "CartPole-v1", seed, 1.0,
                      cost={"reward_or_policy_learning": {"env_steps": 0, "wall_s": learn_s},
                            "rl": {"env_steps": 0, "wall_s": rl_s}, "eval": {"wall_s": eval_s}})

    recs = [rec("solo-irl", 0, 3600.0, 1800.0, 360.0), rec("solo-irl", 1, 7200.0, 0.0, 0.0),
            record("expert", "CartPole-v1", 0, 500.0, cost={"eval": {"wall_s": 1800.0}})]
    # Neither a sweep point (Fig. 8's runs) nor another budget's run is part of this section's grid.
    sweep = rec("solo-irl", 0, 36000.0, 0.0, 0.0).model_copy(update={"sweep": Sweep(param="noise", value=0.1)})
    other_budget = record("solo-irl", "CartPole-v1", 0, 1.0, budget="smoke",
                          cost={"reward_or_policy_learning": {"env_steps": 0, "wall_s": 36000.0}})
    total = cost_table([*recs, sweep, other_budget], "quick").split("\n\n")[1]
    # 1 + 0.5 + 0.1 + 2 + 0.5 h; leaving out a stage, a record or the expert row changes it
    assert "All 3 records of this section sum to **4.1 h**" in total
    assert "learning 3.0 h, RL 0.5 h, evaluation 0.6 h" in total
    assert "seed 0 2.1 h (2 records), seed 1 2.0 h (1 record)" in total


def _auc_run(m, seed, mean, auc=None, env="A"):
    return record(m, env, seed, mean, diagnostics={} if auc is None else {"auc_reward_expert_vs_random": auc})


def test_rank_correlation_of_auc_and_score():
    from bench.report.stats import auc_score_rank_correlation

    run = _auc_run
    refs = [run("expert", 0, 100.0), run("random", 0, 0.0)]
    agreeing = [run("x", 0, 10.0, 0.2), run("x", 1, 50.0, 0.6), run("y", 0, 90.0, 0.9), run("y", 1, 30.0, 0.4)]
    rank = auc_score_rank_correlation(refs + agreeing).pooled
    assert (rank.rho, rank.runs, rank.seeds) == (pytest.approx(1.0), 4, 2)
    flipped = [run(r.method, r.seed, 100.0 - r.score, r.diagnostics.auc_reward_expert_vs_random) for r in agreeing]
    rank = auc_score_rank_correlation(refs + flipped).pooled
    assert (rank.rho, rank.runs) == (pytest.approx(-1.0), 4)
    assert auc_score_rank_correlation(refs + agreeing[:2]) is None  # too few runs to rank
    # three runs are enough; AUCs spanning exactly 0..1 and scores exactly random..expert are a spread
    span = [run("x", 0, 0.0, 0.0), run("x", 1, 50.0, 0.5), run("y", 0, 100.0, 1.0)]
    rank = auc_score_rank_correlation(refs + span).pooled
    assert (rank.rho, rank.runs) == (pytest.approx(1.0), 3)
    # but resampling its two seeds draws seed 1 (one run) twice in 1 resample of 4: too many without a ρ
    assert rank.ci95 is None
    same_auc = [run(r.method, r.seed, r.score, 0.5) for r in agreeing]
    assert auc_score_rank_correlation(refs + same_auc) is None  # nothing to rank by: no ρ, not ρ = nan


def test_rank_correlation_within_each_env_undoes_what_pooling_envs_makes():
    """Env A's rewards rank well and its RL scores well, env B's neither; inside each env the better reward
    scores worse. Pooled, ρ is positive (env difficulty); within each env it is −1."""
    from bench.report.stats import auc_score_rank_correlation

    run = _auc_run
    refs = [run("expert", 0, 100.0, env=e) for e in "AB"] + [run("random", 0, 0.0, env=e) for e in "AB"]
    a = [run("x", s, 90.0 - 10 * s, 0.8 + 0.05 * s, env="A") for s in range(3)]  # AUC 0.80..0.90, 90..70
    b = [run("x", s, 30.0 - 10 * s, 0.2 + 0.05 * s, env="B") for s in range(3)]  # AUC 0.20..0.30, 30..10
    rank = auc_score_rank_correlation(refs + a + b)
    assert rank.pooled.runs == 6 and rank.pooled.rho > 0.3
    assert {e: (c.rho, c.runs) for e, c in rank.by_env.items()} == {"A": (pytest.approx(-1.0), 3),
                                                                  "B": (pytest.approx(-1.0), 3)}
    low, high = rank.pooled.ci95
    assert -1.0 <= low <= rank.pooled.rho <= high <= 1.0 and low < high
    # an env with fewer than three runs gets no ρ of its own, but its runs count in the pooled one
    rank = auc_score_rank_correlation(refs + a + b[:2])
    assert set(rank.by_env) == {"A"} and rank.pooled.runs == 5


def test_rank_correlation_interval_narrows_with_more_agreeing_runs():
    from bench.report.stats import auc_score_rank_correlation

    refs = [_auc_run("expert", 0, 100.0), _auc_run("random", 0, 0.0)]
    rng = np.random.default_rng(0)

    def runs(n):  # score follows AUC with noise
        auc = rng.uniform(0, 1, n)
        return [_auc_run("x", s, 100 * a + rng.normal(0, 15), a) for s, a in enumerate(auc)]

    few, many = (auc_score_rank_correlation(refs + runs(n)).pooled.ci95 for n in (8, 80))
    assert many[1] - many[0] < few[1] - few[0]
    assert many[0] > 0.5  # 80 runs of a strong relation: the interval is clear of 0


def test_normalised_scores_say_which_envs_and_seeds_each_method_covers():
    from bench.report.stats import normalised

    recs = [record(m, e, s, v) for m, e, s, v in [
        ("expert", "A", 0, 100.0), ("random", "A", 0, 0.0), ("expert", "B", 0, 10.0), ("random", "B", 0, -10.0),
        ("x", "A", 0, 50.0), ("x", "A", 1, 100.0), ("x", "A", 2, 0.0), ("x", "B", 0, 0.0),  # B: seed 0 only
        ("y", "A", 0, 25.0), ("y", "A", 1, 75.0),
    ]]
    scores, covered = normalised(recs)
    assert covered == {"x": ["A", "B"], "y": ["A"]}
    assert scores["x"].tolist() == [[0.5, 0.5]]  # seeds run on both envs only: seed 0
    assert scores["y"].tolist() == [[0.25], [0.75]]


def test_rank_correlation_interval_is_the_95_percent_percentile_interval():
    """Checked against an independent bootstrap (numpy's own resampling, 20000 resamples, ranks by rankdata): the
    interval's ends are its 2.5th and 97.5th percentiles. A 90% or a 99% interval is further from them than the
    tolerance allows (asserted below, so this test can tell the levels apart)."""
    from scipy.stats import rankdata

    from bench.report.stats import auc_score_rank_correlation

    rng = np.random.default_rng(1)
    auc = rng.uniform(0, 1, 15)
    score = 100 * auc + rng.normal(0, 40, 15)  # a weak relation: a wide bootstrap distribution
    refs = [_auc_run("expert", 0, 100.0), _auc_run("random", 0, 0.0)]
    runs = [_auc_run("x", s, v, a) for s, (a, v) in enumerate(zip(auc, score, strict=True))]
    rank = auc_score_rank_correlation(refs + runs).pooled  # one run per seed: the seed bootstrap is the run one

    picks = np.random.default_rng(7).integers(0, 15, (20000, 15))
    ranked_auc, ranked_score = (rankdata(x[picks], axis=1) for x in (auc, score / 100))
    spread = (np.ptp(ranked_auc, axis=1) > 0) & (np.ptp(ranked_score, axis=1) > 0)
    a, s = (x[spread] - x[spread].mean(axis=1, keepdims=True) for x in (ranked_auc, ranked_score))
    rhos = (a * s).sum(axis=1) / np.sqrt((a * a).sum(axis=1) * (s * s).sum(axis=1))
    tolerance = 0.04  # Monte Carlo error of a tail percentile from the function's 2000 resamples, ~4 sd
    expected = np.percentile(rhos, [2.5, 97.5])
    assert rank.ci95 == pytest.approx(tuple(expected), abs=tolerance)
    for other in ([5, 95], [0.5, 99.5]):
        assert np.abs(np.percentile(rhos, other) - expected).max() > 2 * tolerance


def test_rank_correlation_interval_resamples_seeds_not_runs():
    """Runs of one seed are not independent (they share its expert, demonstrations and RNG stream). Five runs per
    seed that each repeat their seed's one (AUC, score) pair carry no more evidence than the seed's single run: a
    seed bootstrap gives the same interval for both; a run bootstrap would narrow it (it narrows it to about a
    third here, so this test fails on one)."""
    from bench.report.stats import auc_score_rank_correlation

    rng = np.random.default_rng(3)
    auc = rng.uniform(0, 1, 6)
    score = 100 * auc + rng.normal(0, 40, 6)
    refs = [_auc_run("expert", 0, 100.0), _auc_run("random", 0, 0.0)]
    single = [_auc_run("x", s, v, a) for s, (a, v) in enumerate(zip(auc, score, strict=True))]
    repeated = [_auc_run(m, s, v, a) for s, (a, v) in enumerate(zip(auc, score, strict=True)) for m in "abcde"]
    one, five = (auc_score_rank_correlation(refs + runs).pooled for runs in (single, repeated))
    assert (one.runs, five.runs) == (6, 30)
    width = lambda c: c.ci95[1] - c.ci95[0]  # noqa: E731
    assert width(five) == pytest.approx(width(one), rel=0.25)


def test_a_methods_interval_does_not_depend_on_which_other_methods_share_the_call():
    """Findings bootstraps the compared methods, the normalised-scores table every method of an env set: the same
    scores must get the same interval in both (and in the profile's bands). Fails where a method's resampling
    seed is its index among the call's methods."""
    rng = np.random.default_rng(3)
    a, b = rng.uniform(size=(3, 4)), rng.uniform(size=(3, 4))
    assert aggregates({"gail": a})["gail"] == aggregates({"bc": b, "gail": a})["gail"]
    taus = np.linspace(0, 1, 5)
    alone, together = performance_profiles({"gail": a}, taus)[1], performance_profiles({"bc": b, "gail": a}, taus)[1]
    np.testing.assert_array_equal(alone["gail"], together["gail"])
