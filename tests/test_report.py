import json
import re

import numpy as np
import pytest
from fakes import record as typed
from fakes import unwrapped, write_record

from bench.report.build import build, write_report
from bench.report.measures import beyond_survival, terminated_fraction
from bench.report.records import collect
from bench.report.sections.deviations import machines
from bench.report.sections.quality import reward_quality
from bench.report.sections.table1 import beyond_survival_table


def _text(root, budgets=("quick", "paper")):
    return unwrapped(build(root, root / "figures", budgets)[0])


def _record(root, method, env, seed, mean, budget="quick", protocol=None, **extra):
    if protocol is not None:  # records made before the protocol was an axis have no such field
        extra["protocol"] = protocol
    write_record(root / "runs" / method / env / budget / f"seed{seed}-{protocol or 'x'}", method, env, seed, mean,
                 budget, **extra)


def test_table_shows_numbers_dashes_and_paper(tmp_path):
    _record(tmp_path, "bc", "CartPole-v1", 0, 480.0)
    _record(tmp_path, "bc", "CartPole-v1", 1, 500.0)
    _record(tmp_path, "expert", "Hopper-v5", 0, 3500.0)
    text = _text(tmp_path)
    bc = next(line for line in text.splitlines() if line.startswith("| bc |"))
    assert "490.00 ± 10.00 (n=2×10)" in bc and "| 500.00 |" in bc  # ours, then the paper's BC number
    assert "| – |" in bc  # no BC run on Hopper
    expert = next(line for line in text.splitlines() if line.startswith("| expert |"))
    assert "| 3500.00 (n=1×10) |" in expert and "3682.28" in expert  # one seed: no spread to show


def test_a_budget_with_only_reference_rows_says_so_without_empty_tables(tmp_path):
    _record(tmp_path, "bc", "CartPole-v1", 0, 480.0)
    _record(tmp_path, "expert", "CartPole-v1", 0, 500.0, budget="paper")
    _record(tmp_path, "random", "CartPole-v1", 0, 22.0, budget="paper")
    paper = _text(tmp_path).split("## Budget `paper`")[1].split("## Experts")[0]
    assert "500.00 (n=1×10)" in paper and "No method has finished at this budget yet" in paper
    assert "###" not in paper.replace("### Table 1", "") and "Survival-bias" not in paper


def test_corrupted_record_is_named_not_fatal(tmp_path):
    _record(tmp_path, "bc", "CartPole-v1", 0, 480.0)
    bad = tmp_path / "runs" / "bc" / "CartPole-v1" / "quick" / "seed1-x" / "record.json"
    bad.parent.mkdir(parents=True)
    bad.write_text("{not json")
    problems = write_report(tmp_path, tmp_path / "REPORT.md")
    assert problems and "seed1-x/record.json" in problems[0]
    assert "seed1-x/record.json" in (tmp_path / "REPORT.md").read_text()


@pytest.mark.slow
def test_report_from_a_real_smoke_run_writes_figures_and_the_right_numbers(tmp_path, monkeypatch):
    from bench.core.config import load_budget
    from bench.run.inputs import Job, prepare
    from bench.run.pipeline import run_job
    from bench.run.runner import Grid, run_grid

    budget = load_budget("smoke")
    records = run_grid(Grid(["solo-irl", "logreg-irl", "constant"], ["CartPole-v1"], [0], budget, tmp_path))
    inputs = prepare("CartPole-v1", budget, tmp_path)
    for v in (0.01, 0.1):
        run_job(Job("solo-irl", "CartPole-v1", 0), inputs, tmp_path, sweep={"param": "noise_std", "value": v})
    out = tmp_path / "REPORT.md"
    assert write_report(tmp_path, out, budgets=("smoke",)) == []
    text = out.read_text()
    solo = next(r for r in records if r.method == "solo-irl")
    # the policy ladder: six rungs, the expert's first, the random policy's last (a 500-scoring smoke expert aside)
    ladder = solo.diagnostics.ladder_true_return
    assert len(ladder) == 6 and len(solo.diagnostics.ladder_learned_return) == 6
    assert len(list((tmp_path / "demos" / "CartPole-v1").glob("ladder*.npz"))) == 6
    row = next(line for line in text.splitlines() if line.startswith("| solo-irl |"))
    assert f"| {solo.score:.2f} (n=1×3) |" in row and "449.11" in row
    section = text.split("### Normalised scores")[1].split("###")[0]
    normalised = [line for line in section.splitlines() if line.startswith("| solo")]
    refs = {r.method: r.score for r in collect(tmp_path).records if r.method in ("expert", "random")}
    if refs["expert"] > refs["random"]:
        assert normalised and "[–]" in normalised[0]  # one seed: no bootstrap interval
        assert (tmp_path / "figures" / "profile-smoke.png").exists()
    else:  # a smoke expert (3000 steps) can score below random: then no number, and the reason
        assert not normalised and f"expert {refs['expert']:.2f} ≤ random {refs['random']:.2f}" in section
    assert "Survival control (`constant`" in text and "Fig. 8" in text
    figures = {p.name for p in (tmp_path / "figures").glob("*.png")}
    assert {"dynamics-smoke-CartPole-v1.png", "states-smoke-CartPole-v1.png",
            "reward-maps-smoke-CartPole-v1.png", "rl-curves-smoke-CartPole-v1.png",
            "sweep-solo-irl-CartPole-v1-smoke.png", "lifts-smoke-CartPole-v1.png"} <= figures
    assert "](figures/dynamics-smoke-CartPole-v1.png)" in text
    # regenerated from the same records into an empty directory, stale figures left in place (so that a figure
    # written and not referenced would stay): byte-identical, figures too (seaborn's unseeded bootstrap once
    # made them differ), and every figure written is referenced
    again = tmp_path / "again"
    monkeypatch.setattr("bench.report.build._drop_stale_figures", lambda text, figures_dir: None)
    assert write_report(tmp_path, again / "REPORT.md", again / "figures", budgets=("smoke",)) == []
    assert (again / "REPORT.md").read_text() == text
    assert {p.name for p in (again / "figures").iterdir()} == set(re.findall(r"\]\(figures/([^)]+)\)", text))
    for name in figures:
        assert (again / "figures" / name).read_bytes() == (tmp_path / "figures" / name).read_bytes(), name
    # the reward map again over the range the trained policy reaches, with its states (issue: rewards off the data)
    with np.load(solo.dir / "reward_map.npz") as z:
        grid = {k: z[k] for k in z.files}
    states = grid["policy_states"]
    assert 0 < len(states) <= 2000 and states.shape[1] == 2
    for axis, key in ((0, "x"), (1, "y")):
        data_lo, data_hi = grid[key][0], grid[key][-1]
        lo, hi = grid[f"policy_{key}"][0], grid[f"policy_{key}"][-1]
        assert lo <= data_lo + 1e-6 and hi >= data_hi - 1e-6  # the data's range, widened to the policy's
        assert lo <= np.percentile(states[:, axis], 0.5) and hi >= np.percentile(states[:, axis], 99.5)
    assert grid["policy_reward"].shape == grid["reward"].shape


def test_the_controls_under_fixed_are_judged_against_their_acceptance_bounds(tmp_path):
    """Survival control ≤ 0.15 normalised, RL on the true reward ≥ 0.7 (issue 28's acceptance tests)."""
    for env, constant, true_reward in (("CartPole-v1", 40.0, 700.0), ("Hopper-v5", 200.0, 690.0)):
        _record(tmp_path, "expert", env, 0, 1000.0, protocol="fixed")
        _record(tmp_path, "random", env, 0, 0.0, protocol="fixed")
        _record(tmp_path, "constant", env, 0, constant, protocol="fixed")
        _record(tmp_path, "env-reward", env, 0, true_reward, protocol="fixed")
    text = _text(tmp_path)
    lines = text.splitlines()
    assert "(normalised ≤ 0.15)" in text and "normalised ≥ 0.7" in text  # the bounds, said once in How to read
    line = next(line for line in lines if line.startswith("Survival control"))
    assert "CartPole-v1: 40.00 (n=1×10), normalised 0.04: holds" in line
    assert "Hopper-v5: 200.00 (n=1×10), normalised 0.20: FAILS" in line
    findings = text.split("## How to read")[0]
    assert ("`constant` ≤ 0.15 normalised (mean over seeds) on CartPole-v1, Hopper-v5: FAILS on Hopper-v5 (0.20)."
            in findings)
    assert ("`env-reward` ≥ 0.7 normalised (mean over seeds) on CartPole-v1, Hopper-v5: FAILS on Hopper-v5 (0.69)."
            in findings)
    line = next(line for line in lines if line.startswith("RL-budget ceiling"))
    assert "CartPole-v1: 700.00 (n=1×10), normalised 0.70: holds" in line
    assert "Hopper-v5: 690.00 (n=1×10), normalised 0.69: FAILS" in line


def test_a_control_that_holds_on_the_mean_names_the_seed_past_its_bound(tmp_path):
    """The bound is on the mean over seeds; a single seed past it (a constant-reward policy that happened to stand
    for the whole episode, paid the healthy bonus) is named beside the verdict, and only that seed."""
    for seed, constant in ((0, 0.0), (1, 10.0), (2, 290.0)):
        _record(tmp_path, "expert", "Hopper-v5", seed, 1000.0, protocol="fixed")
        _record(tmp_path, "random", "Hopper-v5", seed, 0.0, protocol="fixed")
        _record(tmp_path, "constant", "Hopper-v5", seed, constant, protocol="fixed")
    text = _text(tmp_path)
    line = next(line for line in text.splitlines() if line.startswith("Survival control"))
    assert "normalised 0.10: holds (on the mean; alone past the bound: seed 2 at 0.29)" in line
    assert ("`constant` ≤ 0.15 normalised (mean over seeds) on Hopper-v5: holds; alone past the bound: Hopper-v5 "
            "seed 2 (0.29).") in text.split("## How to read")[0]


def test_a_control_within_its_bound_on_every_seed_says_so(tmp_path):
    """Issue 51 asks the bound of every seed; a mean that holds with no seed past it says so, one seed alone does
    not claim "every seed"."""
    for seed, constant in ((0, 0.0), (1, 100.0), (2, 140.0)):
        _record(tmp_path, "expert", "Hopper-v5", seed, 1000.0, protocol="fixed")
        _record(tmp_path, "random", "Hopper-v5", seed, 0.0, protocol="fixed")
        _record(tmp_path, "constant", "Hopper-v5", seed, constant, protocol="fixed")
    _record(tmp_path, "expert", "CartPole-v1", 0, 500.0, protocol="fixed")
    _record(tmp_path, "random", "CartPole-v1", 0, 0.0, protocol="fixed")
    _record(tmp_path, "constant", "CartPole-v1", 0, 10.0, protocol="fixed")
    findings = _text(tmp_path).split("## How to read")[0]
    assert "`constant` ≤ 0.15 normalised (mean over seeds) on CartPole-v1, Hopper-v5: holds." in findings
    (tmp_path / "runs" / "constant" / "CartPole-v1").rename(tmp_path / "cp-constant")
    findings = _text(tmp_path).split("## How to read")[0]
    assert ("`constant` ≤ 0.15 normalised (mean over seeds) on Hopper-v5: holds, and on every seed."
            in findings)


def test_a_ceiling_that_earns_its_score_unhealthy_is_named_with_its_upright_steps():
    """Under `fixed` the true reward pays forward motion fallen too; a ceiling policy upright on 99 of the expert's
    1000 steps is named with both counts, one upright on 900 is not, and where the bonus was not summed (older
    records) nothing is claimed."""
    from bench.report.sections.table1 import table1

    def run(method, seed, mean, upright):
        ev = {"mean": mean, "n_episodes": 2, "returns": [mean] * 2, "lengths": [1000, 1000]}
        if upright is not None:
            ev["survival_paid"] = [upright - 1.0, upright + 1.0]
        return typed(method, "Hopper-v5", seed, mean, protocol="fixed", eval=ev)

    refs = [run("expert", s, 3600.0, 1000.0) for s in (0, 1)] + [run("random", s, 0.0, 20.0) for s in (0, 1)]
    fallen = table1([*refs, run("env-reward", 0, 3000.0, 90.0), run("env-reward", 1, 3000.0, 108.0),
                     run("env-reward", 2, 3000.0, None)], "quick-fixed")
    assert "Hopper-v5: upright on 99 of 1000 steps (expert 1000; n=2 seeds)" in fallen
    upright = table1([*refs, run("env-reward", 0, 3000.0, 900.0)], "quick-fixed")
    assert "earns it mostly unhealthy" not in upright
    unsummed = table1([*refs, run("env-reward", 0, 3000.0, None)], "quick-fixed")
    assert "earns it mostly unhealthy" not in unsummed
    # The bound is relative to the expert's own upright steps, not a fixed count: beside an expert upright on 150,
    # a ceiling upright on 99 (> half of 150) moves like the expert does.
    short_expert = [run("expert", 0, 3600.0, 150.0), run("random", 0, 0.0, 20.0)]
    assert "earns it mostly unhealthy" not in table1([*short_expert, run("env-reward", 0, 3000.0, 99.0)],
                                                     "quick-fixed")
    assert "upright on 70 of 1000 steps (expert 150" in table1([*short_expert, run("env-reward", 0, 3000.0, 70.0)],
                                                                "quick-fixed")


def test_a_reward_only_run_maps_the_data_range_alone(tmp_path):
    from bench.core.config import load_budget
    from bench.run.runner import Grid, run_grid

    rec = run_grid(Grid(["solo-irl"], ["CartPole-v1"], [0], load_budget("smoke"), tmp_path, stages="reward"))[0]
    with np.load(rec.dir / "reward_map.npz") as z:
        assert "reward" in z.files and not any(k.startswith("policy_") for k in z.files)  # no policy: no RL


def test_smoke_runs_stay_out_of_the_report_unless_asked(tmp_path):
    _record(tmp_path, "bc", "CartPole-v1", 0, 480.0)
    _record(tmp_path, "bc", "CartPole-v1", 0, 17.0, budget="smoke")
    assert "Budget `smoke`" not in _text(tmp_path) and "17.00" not in _text(tmp_path)
    assert "17.00 (n=1×10)" in _text(tmp_path, budgets=("smoke",))


def test_each_protocol_gets_its_own_table_fixed_first(tmp_path):
    _record(tmp_path, "constant", "CartPole-v1", 0, 500.0)  # an old record: the paper protocol
    _record(tmp_path, "constant", "CartPole-v1", 0, 8.3, protocol="fixed")
    text = _text(tmp_path)
    fixed, paper = text.index("## Budget `quick`, protocol `fixed`"), text.index("## Budget `quick`, protocol `paper`")
    assert fixed < paper
    assert "8.30 (n=1×10)" in text[fixed:paper] and "500.00" not in text[fixed:paper]
    assert "500.00 (n=1×10)" in text[paper:] and "8.30" not in text[paper:]
    assert "Survival control (`constant`" in text[fixed:paper] and "Survival control (`constant`" in text[paper:]


def test_no_normalised_number_where_the_expert_is_no_better_than_random(tmp_path):
    _record(tmp_path, "expert", "CartPole-v1", 0, 17.0)
    _record(tmp_path, "random", "CartPole-v1", 0, 19.67)
    _record(tmp_path, "bc", "CartPole-v1", 0, 15.0)
    text = _text(tmp_path)
    assert "expert 17.00 ≤ random 19.67" in text
    assert "| bc | CartPole-v1 |" not in text.split("### Normalised scores")[-1]


def test_expert_table_checks_the_target_counts_the_episodes_at_it_and_says_how_training_was_resumed(tmp_path):
    def card(env, mean, returns=None, name="td3-1000000-seed0", **extra):
        path = tmp_path / "experts" / env / name / "scorecard.json"
        path.parent.mkdir(parents=True)
        ev = {"mean": mean, "std": 1.0, "n_episodes": 100}
        if returns:
            ev.update(returns=returns, n_episodes=len(returns))
        path.write_text(json.dumps({"env": env, "algo": "TD3", "timesteps": 1_000_000, "seed": 0, "eval": ev, **extra}))

    # paper: Hopper-v5 3682.28 (95%: 3498), Walker2d-v5 5272.42 (95%: 5009). Hopper: good on two starts, falls on one.
    card("Hopper-v5", 2394.0, returns=[3670.0, 3500.0, 12.0])
    card("Walker2d-v5", 5100.0, resumed_at_step=550_000, replay_buffer_refilled_at=[550_000])
    card("Walker2d-v5", 4000.0, name="td3-1000000-seed0-abc123")  # same seed and steps, other hyperparameters
    lines = _text(tmp_path).split("## Experts")[1].splitlines()
    hopper = next(line for line in lines if line.startswith("| Hopper-v5 |"))
    walker, other_walker = [line for line in lines if line.startswith("| Walker2d-v5 |")]
    assert "| no (3498) | 2/3 |" in hopper and "| yes (5009) | – |" in walker  # Walker's card has no returns
    assert walker.count("550,000") == 2 and "550,000" not in hopper
    # which budgets run with each expert: Hopper's budgets name another seed (budgets.toml `expert_seed`)
    assert walker.endswith("| `quick`, `paper` |") and hopper.endswith("| – |")
    assert "4000.00" in other_walker and other_walker.endswith("| – |")  # the key name decides, not the seed


def test_terminated_fraction_reads_the_flag_or_falls_back_on_the_time_limit():
    old = typed("x", "CartPole-v1", eval={"n_episodes": 3, "lengths": [500, 421, 24]})  # before `terminated` was
    assert terminated_fraction(old) == 2 / 3
    new = typed("x", "Hopper-v5", eval={"n_episodes": 2, "lengths": [1000, 1000], "terminated": [True, False]})
    assert terminated_fraction(new) == 0.5


def test_fig8_puts_the_grid_run_at_the_spec_noise_beside_the_sweep_with_reference_lines(tmp_path):
    def record(method, seed, mean, sweep=None, auc=None):
        key = f"seed{seed}-{'x' if sweep is None else str(sweep).replace('.', 'p')}"
        write_record(tmp_path / "runs" / method / "Walker2d-v5" / "quick" / key, method, "Walker2d-v5", seed,
                     eval={"mean": mean, "std": 5.0 * (seed + 1), "lengths": [1000] * 9 + [10]},
                     diagnostics={} if auc is None else {"auc_reward_expert_vs_random": auc},
                     sweep=None if sweep is None else {"param": "noise_std", "value": sweep})

    record("solo-irl", 0, 100.0, sweep=0.01, auc=0.2)
    record("solo-irl", 1, 300.0, sweep=0.01, auc=0.4)
    record("solo-irl", 0, 50.0, sweep=1.0)
    record("solo-irl", 0, 700.0, auc=0.9)  # the grid's run, at the spec's N(0, 0.1): σ = 0.316
    record("constant", 0, 657.0)
    record("env-reward", 0, 458.0)
    text = _text(tmp_path)
    fig8 = text.split("## Fig. 8: noise sensitivity")[1].split("## Experts")[0]
    rows = [line for line in fig8.splitlines() if line.startswith("| 0") or line.startswith("| 1 ")]
    assert [r.split(" | ")[:4] for r in rows] == [
        ["| 0.01", "sweep", "0, 1", "200.00 ± 100.00"],
        ["| 0.316", "env spec", "0", "700.00"],
        ["| 1", "sweep", "0", "50.00"],
    ]
    assert "| 7.50 | 0.30 |" in rows[0] and "| 10% (901) |" in rows[0]  # episode std, AUC, terminated (length): means
    assert "bars: std over evaluation episodes (one seed per point)" in fig8  # not every point has two seeds
    assert "constant 657.00" in fig8 and "env-reward 458.00" in fig8  # the reference lines, named
    assert (tmp_path / "figures" / "sweep-solo-irl-Walker2d-v5-quick.png").exists()
    # The grid's run is still a Table 1 cell; the sweep runs are not.
    assert "| solo-irl | 700.00 (n=1×10) |" in text


def test_spec_noise_std_is_the_single_normal_sigma_or_none():
    from bench.report.measures import spec_noise_std

    assert abs(spec_noise_std("Walker2d-v5") - 0.1**0.5) < 1e-12  # the paper's N(0, 0.1) read as a variance
    assert spec_noise_std("BipedalWalker-v3") is None  # Table 5: per-dimension σ and label noise


def test_deviations_list_grid_runs_only_and_name_the_env_spec_sentinel():
    from bench.report.sections.deviations import deviations

    def rec(noise_std, sweep):
        return typed("solo-irl", "Walker2d-v5", config={"method": {"hidden": 256, "noise_std": noise_std}},
                     sweep={"param": "noise_std", "value": noise_std} if sweep else None)

    grid_only = [line for line in deviations([rec(-1.0, False)]) if "/ solo-irl" in line]
    assert grid_only == ["- `quick` / solo-irl: `hidden` = 256 (paper/default 1024)"]
    with_sweep = [line for line in deviations([rec(-1.0, False), rec(0.01, True)]) if "/ solo-irl" in line]
    assert with_sweep == grid_only  # the sweep's σ belongs to Fig. 8, not to the budget's deviations
    off_spec = [line for line in deviations([rec(0.5, False)]) if "/ solo-irl" in line]
    assert "`noise_std` = 0.5 (paper/default env spec, App. B.1)" in off_spec[0]


def test_deviations_name_the_envs_of_a_per_env_setting():
    """quick's GAIL: 2e5 steps with imitation's PPO on CartPole, the RL stage's PPO for 1e6 on the continuous envs."""
    from bench.report.sections.deviations import deviations

    def rec(env, **cfg):
        return typed("gail", env, config={"method": {"demo_batch_size": 512, **cfg}})

    [line] = [line for line in deviations([rec("CartPole-v1", total_timesteps=200_000),
                                            rec("Hopper-v5", total_timesteps=1_000_000, generator="ppo-normalized"),
                                            rec("Walker2d-v5", total_timesteps=1_000_000, generator="ppo-normalized")])
              if "/ gail" in line]
    assert line == ("- `quick` / gail: `demo_batch_size` = 512 (paper/default 1024), "
                    "`generator` = ppo-normalized (paper/default None) on Hopper-v5, Walker2d-v5, "
                    "`total_timesteps` = 1000000 (paper/default 800000) on Hopper-v5, Walker2d-v5, "
                    "`total_timesteps` = 200000 (paper/default 800000) on CartPole-v1")


def test_reward_quality_names_learned_rewards_that_collapsed_to_a_constant():
    def record(method, seed, reward_std):
        return typed(method, "CartPole-v1", seed, 500.0, "paper", eval={"n_episodes": 1, "terminated": [False]},
                     diagnostics={"auc_reward_expert_vs_random": 0.5, "reward_std_expert_and_random": reward_std,
                                  "mean_reward_expert": -0.00348})

    # seed 2: weight decay's residue (2.3e-7, LogReg-IRL on BipedalWalker-v3); seed 3: the smallest reward that
    # ranks states here (3e-4)
    text = reward_quality([record("logreg-irl", 0, 0.0), record("logreg-irl", 1, 0.3), record("constant", 0, 0.0),
                           record("logreg-irl", 2, 2.3e-7), record("logreg-irl", 3, 3e-4)], "paper")
    flagged = next(line for line in text.splitlines() if line.startswith("Learned rewards that came out constant"))
    assert "logreg-irl on CartPole-v1 seed 0" in flagged and "logreg-irl on CartPole-v1 seed 2" in flagged
    assert "seed 0 (-0.00348)" in flagged  # its value, sign kept (two decimals print -0.00)
    assert "under budget `paper`, protocol `paper`" in flagged  # two sections' lists never read as one said twice
    assert "seed 1" not in flagged and "seed 3" not in flagged
    assert "constant on" not in flagged  # the control itself
    assert "came out constant" not in reward_quality([record("logreg-irl", 1, 0.3)], "paper")


def test_reward_quality_gives_the_policys_absorbing_share_and_what_rl_was_paid_live_and_absorbing():
    """A `fixed` BipedalWalker run whose evaluation episodes absorbed 1500 of 1600 and 0 of 1600 steps, and whose
    RL spent 3 of 4 steps absorbing, paid 2.0 on its live step and 0.5 on average on the absorbing ones."""
    tally = {"steps": 4, "absorbing_steps": 3, "reward_sum_live": 2.0, "reward_sum_absorbing": 1.5}
    fell = typed("red", "BipedalWalker-v3", 0, -100.0, "quick", protocol="fixed",
                 eval={"n_episodes": 2, "terminated": [False, False], "lengths": [1600, 1600],
                       "absorbing_steps": [1500, 0]},
                 diagnostics={"auc_reward_expert_vs_random": 1.0},
                 cost={"rl": {"env_steps": 4, "wall_s": 1.0, "tally": tally}})
    older = typed("red", "BipedalWalker-v3", 1, -100.0, "quick", protocol="fixed",
                  eval={"n_episodes": 1, "terminated": [False], "lengths": [1600]},
                  diagnostics={"auc_reward_expert_vs_random": 1.0}, cost={"rl": {"env_steps": 4, "wall_s": 1.0}})
    rows = {line.split(" | ")[2]: line for line in reward_quality([fell, older], "quick-fixed").splitlines()
            if line.startswith("| red |")}
    assert "| 0% (1600, 47% absorbing) | 75% (2 / 0.5) |" in rows["0"]
    assert "| 0% (1600) | – |" in rows["1"]  # made before either was logged


def test_return_beyond_survival_subtracts_the_healthy_bonus_of_each_step_but_a_falls_last(tmp_path, monkeypatch):
    still = {"mean": 1003.0, "std": 1.0, "n_episodes": 2, "returns": [1002.0, 1004.0], "lengths": [1000, 1000],
             "terminated": [False, False]}
    stands_still = typed("solo-irl", "Hopper-v5", eval=still)
    fall = {"mean": 60.0, "n_episodes": 1, "returns": [60.0], "lengths": [11], "terminated": [True]}
    falls = typed("solo-irl", "Hopper-v5", eval=fall)
    assert beyond_survival(stands_still) == pytest.approx(3.0)  # 1000 steps paid: ~all of the score is survival
    assert beyond_survival(falls) == pytest.approx(50.0)  # the falling step earns no bonus
    assert beyond_survival(typed("solo-irl", "CartPole-v1", eval=fall)) is None  # no bonus in CartPole's reward
    write_record(tmp_path / "runs" / "solo-irl" / "Hopper-v5" / "quick" / "seed0-x", "solo-irl", "Hopper-v5",
                 eval=still)
    assert "| solo-irl | 3.00 (n=1×2) | 1000 (1000) |" in _text(tmp_path)
    assert beyond_survival(typed("solo-irl", "Hopper-v5", protocol="fixed", eval=still)) is None  # uncounted bonus
    assert beyond_survival_table({("solo-irl", "Hopper-v5"): [typed("solo-irl", "Hopper-v5", protocol="fixed",
                                                                    eval=still)]}, ["Hopper-v5"]) == ""  # no header
    # The bonus summed by the evaluation counts under either protocol, before the length: under `fixed` a policy
    # upright for 600 and 700 of its 1000 steps earned (1002 - 600 + 1004 - 700) / 2 = 353 moving forward.
    counted = typed("solo-irl", "Hopper-v5", protocol="fixed", eval={**still, "survival_paid": [600.0, 700.0]})
    assert beyond_survival(counted) == pytest.approx(353.0)
    assert beyond_survival(typed("solo-irl", "Hopper-v5", eval={**still, "survival_paid": [990.0, 1000.0]})
                           ) == pytest.approx(8.0)  # not the length's 3.0
    table = beyond_survival_table({("solo-irl", "Hopper-v5"): [counted]}, ["Hopper-v5"])
    assert "| solo-irl | 353.00 (n=1×2) | 650 (1000) |" in table
    from bench.report import measures
    from bench.report.sections import table1 as table1_section

    monkeypatch.setattr(measures, "healthy_reward", lambda env: 2.0)
    monkeypatch.setattr(table1_section, "healthy_reward", lambda env: 2.0)  # a bonus of 2: the same sum is half the steps
    assert "| solo-irl | 353.00 (n=1×2) | 325 (1000) |" in beyond_survival_table({("solo-irl", "Hopper-v5"): [counted]},
                                                                              ["Hopper-v5"])
    monkeypatch.undo()
    from bench.cli import summary_line  # what `bench run` prints as the run finishes

    assert summary_line(counted).endswith("1003.00 ±    1.00 over 2 episodes, 353.00 of it beyond the healthy bonus")
    assert summary_line(stands_still).endswith("over 2 episodes")  # made before the bonus was summed


def test_two_records_of_one_run_count_once_the_later_one(tmp_path):
    _record(tmp_path, "bc", "CartPole-v1", 0, 480.0)  # made before `finished_at` was logged: the older
    _record(tmp_path, "bc", "CartPole-v1", 0, 300.0, protocol="paper", finished_at="2026-12-15T20:00:00+00:00")
    got = collect(tmp_path)
    assert [r.score for r in got.records] == [300.0]
    assert not got.problems
    assert len(got.superseded) == 1 and "seed0-x" in got.superseded[0] and "superseded by" in got.superseded[0]
    bc = next(line for line in _text(tmp_path).splitlines() if line.startswith("| bc |"))
    assert "300.00 (n=1×10)" in bc  # the table and every other section read the same one record


def test_runs_from_a_dirty_tree_are_named(tmp_path):
    _record(tmp_path, "bc", "CartPole-v1", 0, 480.0, git_dirty=True)
    _record(tmp_path, "bc", "CartPole-v1", 1, 480.0, git_dirty=False)
    text = _text(tmp_path)
    line = next(line for line in text.splitlines() if "uncommitted changes" in line)
    assert "runs/bc/CartPole-v1/quick/seed0-x" in line and "seed1-x" not in line
    assert "outside a git checkout" not in text


def test_runs_made_outside_a_git_checkout_are_named(tmp_path):
    """An installed copy of the harness has no commit to record: such a run is named, one that has a commit is not."""
    _record(tmp_path, "bc", "CartPole-v1", 0, 480.0, git_commit=None, git_dirty=None)
    _record(tmp_path, "bc", "CartPole-v1", 1, 480.0)
    line = next(line for line in _text(tmp_path).splitlines() if "outside a git checkout" in line)
    assert "runs/bc/CartPole-v1/quick/seed0-x" in line and "seed1-x" not in line


def test_runs_resumed_on_another_kind_of_machine_are_named(tmp_path):
    def attempts(*cpus):
        return [{"git_commit": "0" * 40, "git_dirty": False, "started_at": f"2026-12-1{i}T00:00:00+00:00",
                 **({"cpu": cpu} if cpu else {})} for i, cpu in enumerate(cpus)]

    _record(tmp_path, "bc", "CartPole-v1", 0, 480.0, attempts=attempts("AMD EPYC, AVX512", "AMD EPYC, AVX2"))
    _record(tmp_path, "bc", "CartPole-v1", 1, 480.0, attempts=attempts("AMD EPYC, AVX2", "AMD EPYC, AVX2"))
    _record(tmp_path, "bc", "CartPole-v1", 2, 480.0, attempts=attempts(None, "AMD EPYC, AVX2"))  # before it was logged
    line = next(line for line in _text(tmp_path).splitlines() if "another kind of machine" in line)
    assert "runs/bc/CartPole-v1/quick/seed0-x" in line and "seed1-x" not in line and "seed2-x" not in line


def test_runs_killed_and_continued_are_named_with_their_attempts(tmp_path):
    def attempts(n):
        return [{"git_commit": "0" * 40, "git_dirty": False, "started_at": f"2026-12-1{i}T00:00:00+00:00"}
                for i in range(n)]

    def rl(**resume):
        return {"rl": {"env_steps": 10_000, "wall_s": 1.0, "resumed_at_step": 6_000, **resume}}

    _record(tmp_path, "bc", "CartPole-v1", 0, 480.0, attempts=attempts(3))
    _record(tmp_path, "bc", "CartPole-v1", 1, 480.0, attempts=attempts(1))
    _record(tmp_path, "red", "CartPole-v1", 0, 480.0, attempts=attempts(2), cost=rl(resumed_inexactly_at=[]))
    _record(tmp_path, "red", "CartPole-v1", 1, 480.0, attempts=attempts(3),
            cost=rl(resumed_inexactly_at=[3_000]))
    _record(tmp_path, "red", "CartPole-v1", 2, 480.0, attempts=attempts(2), cost=rl())  # before exact resumes
    learned = {"reward_or_policy_learning": {"env_steps": 2_000, "wall_s": 1.0}}
    _record(tmp_path, "gail", "CartPole-v1", 0, 480.0, attempts=attempts(3), cost=learned,
            diagnostics={"generator_resumes": [[10, 0], [20, 1]]})
    _record(tmp_path, "gail", "CartPole-v1", 1, 480.0, attempts=attempts(2), cost=learned)  # before it was logged
    line = next(line for line in _text(tmp_path).splitlines() if "killed and continued" in line)
    assert "`runs/bc/CartPole-v1/quick/seed0-x` (3)" in line and "bc/CartPole-v1/quick/seed1-x" not in line
    assert "(6 of 7;" in line
    assert "`runs/gail/CartPole-v1/quick/seed1-x` (2; learning: not logged)" in line
    assert "`runs/gail/CartPole-v1/quick/seed0-x` (3; generator: round 10 envs reset, round 20 exact)" in line
    assert "`runs/red/CartPole-v1/quick/seed0-x` (2; RL exact)" in line
    assert "`runs/red/CartPole-v1/quick/seed1-x` (3; RL: envs reset at 3,000)" in line
    assert "`runs/red/CartPole-v1/quick/seed2-x` (2; RL: envs reset)" in line


def test_speed_options_of_a_paper_run_are_listed_as_its_deviations(tmp_path):
    from bench.core.config import config_dict
    from methods.solo_irl import SoloIRLConfig

    cfg = {**config_dict(SoloIRLConfig()), "amp": "bf16", "dropout_masks": "bits16"}  # as records hold it
    cfg = {k: list(v) if isinstance(v, tuple) else v for k, v in cfg.items()}
    _record(tmp_path, "solo-irl", "CartPole-v1", 0, 9.34, budget="paper", config={"method": cfg})
    line = next(line for line in _text(tmp_path).splitlines() if line.startswith("- `paper` / solo-irl:"))
    assert "`amp` = bf16" in line and "`dropout_masks` = bits16" in line and "hidden" not in line


def test_a_record_with_a_field_nobody_reads_or_one_missing_is_named_not_read(tmp_path):
    """The typed record: a renamed field fails where the record is read, not as a silent "–" in a report cell."""
    _record(tmp_path, "bc", "CartPole-v1", 0, 480.0, evaluation={"mean": 1.0})  # a field the record does not have
    write_record(tmp_path / "runs" / "bc" / "CartPole-v1" / "quick" / "seed1-y", "bc", seed=1, demos=None)
    got = collect(tmp_path)
    assert not got.records and len(got.problems) == 2
    assert "evaluation" in " ".join(got.problems) and "demos" in " ".join(got.problems)


def test_the_reproduction_section_leads_with_auc_and_tells_survival_from_signal(tmp_path):
    from bench.core.config import config_dict, load_budget
    from bench.run.keys import method_config

    quick = config_dict(method_config("solo-irl", load_budget("quick").for_env("CartPole-v1")))  # as records hold it
    runs = tmp_path / "runs"
    diag = {"auc_reward_expert_vs_random": 0.1, "auc_f_expert_vs_random": 0.05, "f_lift_by_dim": [0.1, 2.0, 0.0, 0.5],
            "f_std_expert_and_random": 1.0, "fake_std_over_expert_std_stage1": [1.0, 0.8, 1.0, 1.0]}
    # seed 0's policy falls early and earns more under r̃ than the expert; seed 1's survives and earns less
    returns = ({"discounted_return_policy": 64.0, "discounted_return_expert": 3.0, "discounted_return_random": 33.0},
               {"discounted_return_policy": 2.0, "discounted_return_expert": 3.0, "discounted_return_random": 33.0})
    ends = ({"lengths": [9, 11], "terminated": [True, True], "n_episodes": 2}, {"terminated": [False] * 10})
    for seed in (0, 1):  # seed 1 ran a speed option: still the faithful method
        write_record(runs / "solo-irl" / "CartPole-v1" / "quick" / f"seed{seed}-a", "solo-irl", seed=seed,
                     mean=400.0, diagnostics={**diag, **returns[seed]}, eval=ends[seed],
                     config={"method": {**quick, "amp": "bf16"}} if seed else {})
    write_record(runs / "constant" / "CartPole-v1" / "quick" / "seed0-a", "constant", mean=500.0)
    write_record(runs / "solo-irl" / "CartPole-v1" / "quick" / "seed0-b", "solo-irl", stages="reward",
                 config={"method": {**quick, "fakes": "noisy_input"}},
                 diagnostics={"auc_reward_expert_vs_random": 0.7, "auc_f_expert_vs_random": 0.99})
    text = _text(tmp_path)
    section = text.split("## Does solo-irl reproduce?")[1].split("\n## ")[0]
    quality = next(line for line in section.splitlines() if line.startswith("| quick | paper |"))
    assert "r̃ 0.10, f 0.05; score 400.00 (n=2)" in quality  # reward quality, then the score
    assert "dim 1: +2.00 → 0.80" in section and "1 of 1 rows" in section  # f decides where the fakes contract
    rows = {line.split(" | ")[1]: line for line in section.splitlines() if line.startswith("| solo-irl |")}
    assert "0.05 / 0.10 / 0.80 (0, 1)" in rows["faithful"] and "0.99 / 0.70 / – (0)" in rows["fakes=noisy_input"]
    cart = next(line for line in section.splitlines() if line.startswith("| CartPole-v1 | 449.11 |"))
    assert "| 500.00 |" in cart and "`quick` 500.00 (n=1)" in cart and "consistent with survival alone" in cart
    hopper = next(line for line in section.splitlines() if line.startswith("| Hopper-v5 | 1084.46 |"))
    assert "needs more than survival: 84.46" in hopper
    assert "needs real signal" in next(line for line in section.splitlines() if line.startswith("| BipedalWalker"))
    assert "fakes=noisy_input" in text.split("## Reward-only runs")[1]  # the per-run table stays
    verdicts = {line.split(" | ")[3]: line for line in section.splitlines() if line.startswith("| quick | paper | "
                                                                                               "CartPole-v1 |")}
    assert "| 100% (10) | 64.00 / 3.00 / 33.00 | pays the policy more than the expert: by ending its episodes early |" \
        in verdicts["0"]
    assert "| 0% (500) | 2.00 / 3.00 / 33.00 | below the expert's" in verdicts["1"]


def test_runs_at_other_shared_settings_leave_the_tables_and_are_listed_with_the_difference(tmp_path):
    from bench.core.config import load_budget
    from bench.run.keys import shared_settings

    now = shared_settings(load_budget("quick"), "Hopper-v5")  # what a quick Hopper run is keyed with today
    steps = {**now, "rl_timesteps": now["rl_timesteps"] + 1}
    batch = {**now, "rl_hyperparams": {**now["rl_hyperparams"], "batch_size": 100}}
    runs = tmp_path / "runs"
    write_record(runs / "env-reward/Hopper-v5/quick/seed0-a", "env-reward", "Hopper-v5", 0, 1000.0, config=now)
    write_record(runs / "constant/Hopper-v5/quick/seed0-b", "constant", "Hopper-v5", 0, 574.0, config=steps)
    write_record(runs / "gail/Hopper-v5/quick/seed0-c", "gail", "Hopper-v5", 0, 321.0, config=batch)
    write_record(runs / "expert/Hopper-v5/quick/seed0-d", "expert", "Hopper-v5", 0, 3000.0,
                 config={"eval_episodes": 100, "expert": "another-expert"})
    write_record(runs / "random/Hopper-v5/quick/seed0-e", "random", "Hopper-v5", 0, 18.0,
                 config={"eval_episodes": 100, "expert": None})  # None: the random policy uses no expert
    got = collect(tmp_path)
    assert sorted(r.method for r in got.records) == ["env-reward", "random"]
    other = {r.method: (change.text, change.rl_only) for r, change in got.other_settings}
    assert other == {"constant": (f"rl_timesteps: {now['rl_timesteps'] + 1} → {now['rl_timesteps']}", True),
                     "gail": (f"rl_hyperparams.batch_size: 100 → {now['rl_hyperparams']['batch_size']}", True),
                     "expert": (f"expert: another-expert → {now['expert']}", False)}
    text = _text(tmp_path)
    table1 = text.split("### Table 1")[1].split("###")[0]
    assert "1000.00" in table1 and "574.00" not in table1 and "321.00" not in table1 and "3000.00" not in table1
    listed = text.split("## Records at other settings")[1].split("##")[0]
    assert (f"| quick | paper | Hopper-v5 | rl_hyperparams.batch_size: 100 → {now['rl_hyperparams']['batch_size']} "
            "| gail | 0 | 321.00 (n=1×10) |") in listed
    assert "574.00" in listed and "another-expert" in listed and "1000.00" not in listed


def test_a_run_made_before_its_budget_named_an_rl_setup_is_at_other_settings_and_says_which(tmp_path, monkeypatch):
    from bench.core.config import load_budget
    from bench.report import settings
    from bench.run.keys import shared_settings

    def walker(**rl):
        return shared_settings(load_budget("quick", {"envs": {"Walker2d-v5": rl}}), "Walker2d-v5")

    before = walker(rl_algo=None, rl_timesteps=100_000)  # the env spec's TD3, as quick ran it before
    now = walker(rl_algo="ppo-normalized", rl_timesteps=100_000)
    assert "rl_algo" not in before and now["rl_algo"] == "ppo-normalized", "keyed only where a budget names one"
    monkeypatch.setattr(settings, "settings_now", lambda budget, protocol, env: now)
    runs = tmp_path / "runs"
    write_record(runs / "env-reward/Walker2d-v5/quick/seed0-a", "env-reward", "Walker2d-v5", 0, 900.0, config=before)
    write_record(runs / "env-reward/Walker2d-v5/quick/seed1-b", "env-reward", "Walker2d-v5", 1, 3000.0, config=now)
    write_record(runs / "bc/Walker2d-v5/quick/seed0-c", "bc", "Walker2d-v5", 0, 700.0,
                 config={"expert": now["expert"]})  # a policy: no RL settings in its key
    got = collect(tmp_path)
    assert sorted((r.method, r.seed) for r in got.records) == [("bc", 0), ("env-reward", 1)]
    [(record, change)] = got.other_settings
    assert record.seed == 0 and change.rl_only
    assert change.text == "rl_algo: – → ppo-normalized", "another algorithm's hyperparameters are not listed"


def test_a_reward_learned_at_other_rl_settings_keeps_its_auc_in_the_reproduction_section_but_not_its_score(
        tmp_path):
    from bench.core.config import config_dict, load_budget
    from bench.run.keys import method_config, shared_settings

    now = shared_settings(load_budget("quick"), "Hopper-v5")
    method = config_dict(method_config("solo-irl", load_budget("quick").for_env("Hopper-v5")))
    runs = tmp_path / "runs"
    auc = {"auc_reward_expert_vs_random": 0.11, "auc_f_expert_vs_random": 0.09}
    for seed, cfg in ((0, now), (1, {**now, "rl_timesteps": 7}), (2, {**now, "expert": "another-expert"})):
        write_record(runs / f"solo-irl/Hopper-v5/quick/seed{seed}-a", "solo-irl", "Hopper-v5", seed, 100.0 + seed,
                     config={**cfg, "method": method}, diagnostics=auc)
    text = _text(tmp_path)
    row = next(line for line in text.split("## Does solo-irl reproduce?")[1].splitlines()
               if line.startswith("| quick | paper |"))
    # seeds 0 and 1 learned today's reward (only seed 1's RL differs); seed 2's expert is another one
    assert "r̃ 0.11, f 0.09 (n=2); score at today's RL settings 100.00 (n=1)" in row


def test_a_run_whose_method_settings_its_budget_has_since_changed_for_the_env_is_at_other_settings(tmp_path):
    """quick gives GAIL on Walker2d the RL stage's PPO (`generator`) and its steps: a GAIL record made with
    imitation's CartPole PPO for 2e5 steps leaves Table 1 and says so; so does a run with a field the budget does not
    set changed by `--set` (an ablation through RL), which would otherwise replace that seed's faithful run as the
    later record; a speed option (the paper run's bf16) leaves the run in Table 1."""
    from bench.core.config import config_dict, load_budget
    from bench.run.keys import method_config, shared_settings

    budget = load_budget("quick").for_env("Walker2d-v5")
    now, gail = shared_settings(budget, "Walker2d-v5"), config_dict(method_config("gail", budget))
    assert gail["generator"] == "ppo-normalized"
    before = {k: v for k, v in gail.items() if k != "generator"} | {"total_timesteps": 200_000}
    runs = tmp_path / "runs"
    write_record(runs / "gail/Walker2d-v5/quick/seed0-a", "gail", "Walker2d-v5", 0, 300.0,
                 config={"expert": now["expert"], "method": before})
    write_record(runs / "gail/Walker2d-v5/quick/seed1-b", "gail", "Walker2d-v5", 1, 2000.0,
                 config={"expert": now["expert"], "method": gail}, finished_at="2026-01-01T00:00:00")
    write_record(runs / "gail/Walker2d-v5/quick/seed1-c", "gail", "Walker2d-v5", 1, 50.0,
                 config={"expert": now["expert"], "method": gail | {"demo_batch_size": 512}},
                 finished_at="2026-01-02T00:00:00")
    got = collect(tmp_path)
    assert [(r.seed, r.score) for r in got.records] == [(1, 2000.0)], "the later --set run must not replace it"
    change = {record.dir.name: change for record, change in got.other_settings}
    assert sorted(change) == ["seed0-a", "seed1-c"] and not any(c.rl_only for c in change.values())
    assert change["seed0-a"].text == ("methods.gail.generator: – → ppo-normalized; "
                                      f"methods.gail.total_timesteps: 200000 → {gail['total_timesteps']}")
    assert change["seed1-c"].text == f"methods.gail.demo_batch_size: 512 → {gail['demo_batch_size']}"
    listed = _text(tmp_path).split("## Records at other settings")[1].split("##")[0]
    assert "methods.gail.generator: – → ppo-normalized" in listed and "300.00" in listed and "50.00" in listed

    solo = config_dict(method_config("solo-irl", budget))
    write_record(runs / "solo-irl/Walker2d-v5/quick/seed0-d", "solo-irl", "Walker2d-v5", 0, 10.0,
                 config={**now, "method": solo | {"amp": "bf16"}})
    write_record(runs / "solo-irl/Walker2d-v5/quick/seed1-e", "solo-irl", "Walker2d-v5", 1, 11.0,
                 config={**now, "method": solo | {"checkpoint_every": 7}})  # cannot change a result
    write_record(runs / "solo-irl/Walker2d-v5/quick/seed2-f", "solo-irl", "Walker2d-v5", 2, 12.0,
                 config={**now, "method": solo | {"fakes": "noisy_input"}})  # an option added later, set by --set
    got = collect(tmp_path)
    assert sorted(r.seed for r in got.records if r.method == "solo-irl") == [0, 1], \
        "a speed option or a field outside the run key is not another setting"
    [fakes] = [c.text for r, c in got.other_settings if r.method == "solo-irl"]
    assert fakes == "methods.solo-irl.fakes: noisy_input → generator"


def test_the_rl_settings_table_names_each_envs_algorithm_steps_and_normalisation(monkeypatch):
    from bench.core import config
    from bench.report.sections import deviations as build

    def quick_with_ppo_on_hopper(name):
        return config.load_budget(name, {"envs": {"Hopper-v5": {"rl_algo": "ppo-normalized",
                                                                "rl_timesteps": 123_000}}})

    monkeypatch.setattr(build, "load_budget", quick_with_ppo_on_hopper)
    rows = {row.split(" | ")[1]: row for row in build.rl_settings_table(("quick",))[2:]}
    assert list(rows) == ["CartPole-v1", "BipedalWalker-v3", "Hopper-v5", "Walker2d-v5"]
    assert "| PPO, 4 envs, VecNormalize | 123,000 |" in rows["Hopper-v5"]
    assert "n_epochs=10" in rows["Hopper-v5"] and "SB3 PPO defaults" in rows["Hopper-v5"]
    assert "| PPO, 1 env | 100,000 |" in rows["CartPole-v1"] and "paper Table 3" in rows["CartPole-v1"]


def test_pipeline_deviations_name_each_envs_own_overrides_and_a_runs_line_only_its_envs(monkeypatch):
    from bench.core import config
    from bench.report import settings as build
    from bench.report.settings import budget_deviations

    [every_env] = budget_deviations(["quick"])
    assert "on Hopper-v5: `rl_timesteps` = 2000000 (paper: the env spec), `rl_algo` = ppo-normalized" in every_env
    [hopper] = budget_deviations(["quick"], "Hopper-v5")
    assert "`rl_algo` = ppo-normalized" in hopper and "rl_hyperparams" not in hopper  # TD3's, inert under PPO
    assert "rl_hyperparams" not in budget_deviations(["quick"], "CartPole-v1")[0]  # TD3's, and CartPole runs PPO
    tuned = config.load_budget("quick", {"rl_hyperparams": {"PPO": {"n_epochs": 4}}})
    monkeypatch.setattr(build, "load_budget", lambda name, overrides=None: tuned if name == "quick"
                        else config.load_budget(name, overrides))
    assert "`rl_hyperparams` = " in budget_deviations(["quick"], "CartPole-v1")[0]  # PPO's: what CartPole runs
    assert "on CartPole-v1: `rl_timesteps` = 100000" in every_env and "{'CartPole-v1'" not in every_env
    [cartpole] = budget_deviations(["quick"], "CartPole-v1")
    assert "`rl_timesteps` = 100000" in cartpole and "ppo-normalized" not in cartpole and "on " not in cartpole
    assert budget_deviations(["paper"], "Hopper-v5") == []


def test_ranks_under_both_protocols_say_which_methods_moved(tmp_path):
    runs = tmp_path / "runs"
    scores = {"paper": {"constant": 500.0, "solo-irl": 400.0, "bc": 300.0},
              "fixed": {"constant": 8.0, "solo-irl": 9.0, "bc": 500.0}}
    for protocol, by_method in scores.items():
        cfg = {} if protocol == "paper" else {"protocol": "fixed"}
        for m, score in {"expert": 500.0, "random": 0.0 if protocol == "paper" else 8.0, **by_method}.items():
            for seed in (0, 1):
                write_record(runs / m / "CartPole-v1" / "quick" / f"seed{seed}-{protocol}", m, seed=seed,
                             mean=score + seed, protocol=protocol, config=cfg)
    # a seed run under one protocol alone is no evidence about the protocols: bc's `fixed` seed 2 stays out
    write_record(runs / "bc" / "CartPole-v1" / "quick" / "seed2-fixed", "bc", seed=2, mean=8.0, protocol="fixed",
                 config={"protocol": "fixed"})
    text = _text(tmp_path)
    section = text.split("## Budget `quick`: ranks under `paper` and `fixed`")[1].split("\n## ")[0]
    # under `fixed` constant and solo-irl are 1/492 of the expert–random gap apart: both print 0.00 and tie
    assert "CartPole-v1, 3 methods under both protocols: Spearman's ρ between the two orderings -0.87." in section
    rows = {line.split(" | ")[0].strip("| "): line for line in section.splitlines() if line.startswith("| ")}
    assert rows["bc"].endswith("| 0, 1 | 0.60 (3) | 1.00 (1) | up 2 |")  # (300.5 − 0.5) / 500 under paper
    assert rows["constant"].endswith("| 1.00 (1) | 0.00 (2) | down 1 |")
    assert rows["solo-irl"].endswith("| 0.80 (2) | 0.00 (2) | – |")


def test_the_data_table_gives_each_protocols_files_and_their_share_of_absorbing_transitions(tmp_path):
    from bench.core.config import load_budget
    from bench.core.demos import Demonstrations
    from bench.run.inputs import data_files

    def save(path, obs, next_obs, lengths, rewards, terminated=None):
        n = len(obs)
        path.parent.mkdir(parents=True, exist_ok=True)
        Demonstrations(np.array(obs, dtype=np.float32), np.array(next_obs, dtype=np.float32), np.zeros(n, np.int64),
                       np.array(rewards, dtype=float), np.array(terminated or [False] * n), np.zeros(n, bool),
                       np.array(lengths)).save(path)

    a, b, c = [0.0, 0, 0, 0], [0.1, 0, 0, 0], [0.2, 0, 0, 0]
    fixed = data_files("CartPole-v1", load_budget("quick", {"protocol": "fixed"}), tmp_path)
    save(fixed.demonstrations, [a, b, c, c], [b, c, c, c], [4], [1, 1, 0, 0])  # 2 of 4 absorbing
    # 1 of 4 absorbing; two episodes, the env ended the first
    save(fixed.random_policy, [a, b, a, b], [b, c, b, b], [2, 2], [1, 0, 1, 0], [False, True, False, False])
    fixed.held_out_expert.write_bytes(b"not a zip")  # a damaged file is named, not fatal
    _record(tmp_path, "expert", "CartPole-v1", 0, 500.0, protocol="fixed")
    _record(tmp_path, "x", "CartPole-v1", 0, 100.0, budget="paper")  # paper/paper: no file there, no row
    text = _text(tmp_path).split("## Demonstrations and diagnostic data")[1]
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    assert rows == [
        "| `quick` | `fixed` | CartPole-v1 | demonstrations | 1 (0) | 4 | 4 | 2.00 ± 0.00 | 50.0% |",
        f"| `quick` | `fixed` | CartPole-v1 | held-out expert | unreadable: {fixed.held_out_expert}: not a .npz file "
        "(not a zip archive); save named arrays with numpy.savez | | | | |",
        "| `quick` | `fixed` | CartPole-v1 | random policy | 2 (1) | 4 | 2 | 1.00 ± 0.00 | 25.0% |",
    ]


def test_machines_counts_each_sections_runs_by_the_cpu_that_finished_them():
    def run(seed, protocol, *cpus):
        attempts = [{"git_commit": "0" * 40, "git_dirty": False, "started_at": "2026-12-20T00:00:00+00:00",
                     **({"cpu": c} if c else {})} for c in cpus]
        return typed("bc", "BipedalWalker-v3", seed, 0.0, "quick", protocol=protocol, attempts=attempts)

    # seed 1 was killed on AVX2 and finished on AVX512: the finishing attempt's machine counts
    lines = machines([run(0, "fixed", "AVX2"), run(1, "fixed", "AVX2", "AVX512"), run(2, "fixed", "AVX512"),
                      run(0, "paper", None)])
    assert "- `quick-fixed`: AVX512 2, AVX2 1" in lines
    assert "- `quick`: not logged 1" in lines
    assert machines([run(0, "fixed", "AVX2"), run(1, "paper", "AVX2")]) == []  # one kind: nothing to say


def test_a_run_that_stepped_through_bipedalwalkers_absorbing_tail_is_at_other_settings_rl_only(tmp_path):
    """BipedalWalker's `absorbing_in_rl`: today's quick budget bootstraps the absorbing state there, so a run made
    before (keyed without the field: the env's own, stepping through the tail) is at other settings, RL-only (the
    reward learned is today's), and the reward-quality table counts the falls today's run bootstrapped."""
    from bench.core.config import load_budget
    from bench.run.keys import shared_settings

    now = shared_settings(load_budget("quick", {"protocol": "fixed"}), "BipedalWalker-v3")
    assert now["absorbing_in_rl"] == "bootstrapped"
    stepped = shared_settings(load_budget("quick", {"protocol": "fixed", "envs": {
        "BipedalWalker-v3": {"absorbing_in_rl": "stepped"}}}), "BipedalWalker-v3")
    assert stepped == {k: v for k, v in now.items() if k != "absorbing_in_rl"}  # the env's own: not keyed
    assert "absorbing_in_rl" not in shared_settings(load_budget("quick", {"protocol": "paper"}), "BipedalWalker-v3")
    runs = tmp_path / "runs"
    tally = {"steps": 10, "absorbing_steps": 0, "reward_sum_live": 5.0, "reward_sum_absorbing": 0.0,
             "terminations": 2, "absorbing_value_sum": 3.0}
    for name, config in (("seed0-a", now), ("seed0-b", stepped)):
        write_record(runs / f"red/BipedalWalker-v3/quick/{name}", "red", "BipedalWalker-v3", 0,
                     100.0 if name == "seed0-a" else 200.0, protocol="fixed", config=config,
                     diagnostics={"auc_reward_expert_vs_random": 1.0},
                     cost={"rl": {"env_steps": 10, "wall_s": 1.0,
                                  "tally": tally if name == "seed0-a" else {**tally, "terminations": 0}}})
    got = collect(tmp_path)
    assert [r.score for r in got.records] == [100.0]
    [(record, change)] = got.other_settings
    assert record.score == 200.0 and change.rl_only
    assert change.text == "absorbing_in_rl: the env's own → bootstrapped"
    from bench.report.measures import rl_paid

    # The live mean leaves the bootstrapped values out: (5 - 3) / 10 live steps, not 5 / 10.
    # Each fall paid 1.5 = γ·r(s_T)/(1 − γ) at the default γ 0.99: r(s_T) = 1.5 · 0.01 / 0.99.
    assert rl_paid(got.records[0]) == "0% (0.2 / –); 2 falls bootstrapped (1.5 each: r(s_T) 0.0152 per step)"
