"""The reward-only mode and the ablation options of SOLO-IRL and LogReg-IRL: each option changes what it says,
the defaults are the faithful method, and a reward-only grid stays out of Table 1."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from fakes import unwrapped
from torch import nn
from toy_tasks import ChainLMDP, ring, toy_spec

from bench.core.config import load_budget
from bench.core.envs import get_spec
from bench.report.build import write_report
from bench.report.records import collect
from bench.run.runner import Grid, run_grid
from methods import get_method
from methods.base import RunLog, Task, load_reward
from methods.lmdp import LMDPConfig, lmdp_net

CPU = torch.device("cpu")
SMALL = dict(hidden=16, gen_hidden=16, gen_latent=4, epochs_stage1=2, steps_per_epoch_stage1=10, epochs_stage2=2,
             steps_per_epoch_stage2=10, batch_size=64)
PROBE = ring(1, 20, seed=5).obs


def _solo(**cfg):
    method, log = get_method("solo-irl"), RunLog()
    learned = method.fit(Task(toy_spec(0.3), ring(3, 20, seed=0), None, CPU, None),
                         method.config_cls(**{**SMALL, **cfg}), 0, log)
    return learned.reward, log


@pytest.fixture(scope="module")
def faithful():
    reward, _ = _solo()
    return reward.reward(PROBE, None, PROBE), reward.state_score(PROBE)


@pytest.mark.parametrize("option", [
    {"leaky_slope": 0.2}, {"init": "lecun_normal"}, {"f_dropout_in_stage2": True}, {"fakes": "noisy_input"},
    {"reward_rule": "refined"},
])
def test_each_solo_irl_ablation_changes_the_learned_reward(faithful, option):
    reward, _ = _solo(**option)
    r, f = reward.reward(PROBE, None, PROBE), reward.state_score(PROBE)
    assert np.isfinite(r).all() and np.isfinite(f).all()
    assert not np.allclose(r, faithful[0], rtol=1e-4, atol=0), "the option changed nothing"
    if "f_dropout_in_stage2" in option:  # stage 2 only: f is stage 1's
        np.testing.assert_allclose(f, faithful[1], rtol=1e-6)


def test_reconstruction_only_drops_the_adversarial_term():
    _, log = _solo(adv_weight=0.0)
    for stage in ("stage1", "stage2"):
        loss_g, rec = (np.array([v for _, v in log.curves[f"{stage}_{k}"]]) for k in ("loss_g", "rec"))
        np.testing.assert_allclose(loss_g, rec, rtol=1e-6)  # L_G = L_rec: nothing of Eq. (23) is left
    _, faithful = _solo()
    assert not np.allclose([v for _, v in faithful.curves["stage1_loss_g"]],
                           [v for _, v in faithful.curves["stage1_rec"]])


def test_defaults_are_the_faithful_method():
    cfg = get_method("solo-irl").config_cls()
    assert (cfg.leaky_slope, cfg.init, cfg.f_dropout_in_stage2, cfg.adv_weight, cfg.fakes, cfg.reward_rule) == (
        0.01, "torch", False, 1.0, "generator", "direct")
    assert get_method("logreg-irl").config_cls().optimizer == "adam"


def test_chainer_style_networks():
    net = lmdp_net(5, LMDPConfig(hidden=256, disc_dropout=(0, 0, 0, 0), leaky_slope=0.2, init="lecun_normal"))
    assert {m.negative_slope for m in net if isinstance(m, nn.LeakyReLU)} == {0.2}
    linear = [m for m in net if isinstance(m, nn.Linear)]
    assert all(torch.count_nonzero(m.bias) == 0 for m in linear)
    assert linear[1].weight.std().item() == pytest.approx(256**-0.5, rel=0.05)  # N(0, 1/fan_in)


def test_without_a_generator_the_fakes_are_the_noisy_inputs():
    _, log = _solo(fakes="noisy_input")
    rec = [v for _, v in log.curves["stage1_rec"]]
    # E‖ν‖ for 2-d N(0, 0.3²) noise is 0.3·√(π/2) ≈ 0.376, at every step: nothing learns to denoise
    assert np.mean(rec) == pytest.approx(0.3 * np.sqrt(np.pi / 2), rel=0.15) and np.std(rec) < 0.1


def test_refined_rule_scores_states_through_the_generators():
    reward, _ = _solo(reward_rule="refined")
    assert isinstance(reward.f, nn.Sequential) and isinstance(reward.r, nn.Sequential)


def test_logreg_adamw_and_weight_norm_curves():
    mdp = ChainLMDP()
    expert, base = mdp.sample(mdp.u_star, 20, 30, seed=0), mdp.sample(mdp.p_bar, 20, 30, seed=1)
    method = get_method("logreg-irl")
    small = {k: v for k, v in SMALL.items() if not k.startswith("gen_")}
    out = {}
    for opt in ("adam", "adamw"):
        log = RunLog()
        learned = method.fit(Task(get_spec("CartPole-v1"), expert, base, CPU, None),
                             method.config_cls(**small, optimizer=opt), 0, log)
        out[opt] = learned.reward.reward(np.eye(mdp.k, dtype=np.float32), None, None)
        norms = [k for k in log.curves if k.startswith("stage2_r_weight_norm_layer")]
        assert len(norms) == 4 and all(v > 0 for _, v in log.curves[norms[0]])
    assert not np.allclose(out["adam"], out["adamw"])


def test_reward_only_grid_stays_out_of_table_1(tmp_path):
    budget = load_budget("smoke")
    records = run_grid(Grid(["solo-irl", "constant", "bc"], ["CartPole-v1"], [0], budget, tmp_path, stages="reward"))
    assert [r.method for r in records] == ["solo-irl"]  # the controls and a policy method learn no reward
    rec = records[0]
    assert rec.stages == "reward" and rec.eval is None and rec.cost.rl is None
    assert 0.0 <= rec.diagnostics.auc_f_expert_vs_random <= 1.0
    assert not list((tmp_path / "runs").glob("expert/*/*/*/record.json"))  # no reference rows either
    got = collect(tmp_path)
    assert got.records == [] and len(got.reward_only) == 1 and not got.problems
    write_report(tmp_path, tmp_path / "REPORT.md", budgets=("smoke",))
    text = unwrapped((tmp_path / "REPORT.md").read_text())
    assert "## Reward-only runs" in text and "| solo-irl | CartPole-v1 | smoke | paper | 0 |" in text
    assert "### Table 1" not in text
    # a reward-only run is its own run: the full run of the same config has another key
    full = run_grid(Grid(["solo-irl"], ["CartPole-v1"], [0], budget, tmp_path))
    assert {r.method for r in full} == {"expert", "random", "solo-irl"} and full[-1].eval is not None
    # ...and learns the same reward: the report counts the faithful grid runs as the reward-only row of their config
    assert full[-1].dir != rec.dir
    for auc in ("auc_f_expert_vs_random", "auc_reward_expert_vs_random"):
        assert getattr(full[-1].diagnostics, auc) == getattr(rec.diagnostics, auc)


def test_a_reward_only_dry_run_lists_learning_alone():
    from bench.run.runner import estimate

    rows = estimate(["solo-irl", "constant"], ["CartPole-v1"], [0], load_budget("quick"), stages="reward")
    jobs = {r.job: r for r in rows}
    assert set(jobs) == {"expert CartPole-v1", "solo-irl CartPole-v1 seed 0"}  # no reference rows, no control
    solo = jobs["solo-irl CartPole-v1 seed 0"]
    assert "reward only" in solo.stage and solo.work == "6,000 gradient steps"


def test_rl_on_a_saved_reward_reuses_it_for_another_rl_length_and_stays_out_of_table_1(tmp_path):
    from bench.core.errors import BenchError
    from bench.core.store import REWARD_FILE
    from bench.run.saved_rewards import run_on_saved_reward

    budget = load_budget("smoke")
    learned = run_grid(Grid(["solo-irl"], ["CartPole-v1"], [0], budget, tmp_path, stages="reward"))[0]
    first = run_on_saved_reward(learned.dir, 1024, tmp_path)
    assert first.stages == "rl" and first.reward_from == str(learned.dir.relative_to(tmp_path))
    assert first.cost.rl.env_steps >= 1024 and first.cost.reward_or_policy_learning.env_steps == 0
    assert first.config["rl_timesteps"] == 1024 and first.eval.n_episodes > 0
    # the reward RL trained on is the saved one: the same diagnostics as the run that learned it
    assert first.diagnostics.auc_reward_expert_vs_random == learned.diagnostics.auc_reward_expert_vs_random
    longer = run_on_saved_reward(learned.dir, 2048, tmp_path)
    assert longer.dir != first.dir and longer.cost.rl.env_steps >= 2048
    assert first.cost.rl.env_steps < longer.cost.rl.env_steps  # the steps asked for, not the budget's
    assert run_on_saved_reward(learned.dir, 1024, tmp_path).dir == first.dir  # finished: found, not rerun
    got = collect(tmp_path)
    assert len(got.on_saved_reward) == 2 and got.records == [] and not got.problems
    write_report(tmp_path, tmp_path / "REPORT.md", budgets=("smoke",))
    section = unwrapped((tmp_path / "REPORT.md").read_text()).split("## RL length on a saved reward")[1].split("\n## ")[0]
    assert "1,024 → " in section and "2,048 → " in section
    (learned.dir / REWARD_FILE).unlink()
    with pytest.raises(BenchError, match="not on this machine"):
        run_on_saved_reward(learned.dir, 4096, tmp_path)
    assert not (learned.dir / "work").exists()


def _weights(path) -> list[torch.Tensor]:
    reward = load_reward(path)
    return [t for net in (reward.f, reward.r, reward.v) for t in net.state_dict().values()]


def test_a_lost_reward_is_learned_again_only_if_it_matches_its_record(tmp_path):
    """`bench rl-length --relearn`: a finished run's reward.pt (git-ignored, gone on a fresh machine) is learned again
    from the record's config and kept only if the record's AUCs come out the same; a record it does not reproduce
    is refused in one line and keeps no reward and no checkpoint."""
    from bench.core.errors import BenchError
    from bench.core.store import REWARD_FILE
    from bench.run.saved_rewards import run_on_saved_reward

    learned = run_grid(Grid(["solo-irl"], ["CartPole-v1"], [0], load_budget("smoke"), tmp_path, stages="reward"))[0]
    saved = _weights(learned.dir / REWARD_FILE)
    (learned.dir / REWARD_FILE).unlink()
    record_before = (learned.dir / "record.json").read_text()
    rl = run_on_saved_reward(learned.dir, 1024, tmp_path, relearn=True)
    again = _weights(learned.dir / REWARD_FILE)
    assert len(again) == len(saved) and all(torch.equal(a, b) for a, b in zip(again, saved, strict=True))
    assert (learned.dir / "record.json").read_text() == record_before and not (learned.dir / "work").exists()
    assert rl.diagnostics.auc_reward_expert_vs_random == learned.diagnostics.auc_reward_expert_vs_random

    (learned.dir / REWARD_FILE).unlink()
    tampered = json.loads(record_before)
    tampered["diagnostics"]["auc_f_expert_vs_random"] += 0.01  # a record the relearned reward does not match
    here = tampered["attempts"][0]["cpu"]
    tampered["attempts"].append({**tampered["attempts"][0], "cpu": "another CPU, AVX512"})  # mixed: still tried
    (learned.dir / "record.json").write_text(json.dumps(tampered))
    with pytest.raises(BenchError, match=f"not the same reward .it was learned on .*{here}.*another CPU, AVX512, "):
        run_on_saved_reward(learned.dir, 2048, tmp_path, relearn=True)
    assert not (learned.dir / REWARD_FILE).exists() and not (learned.dir / "work").exists()


def test_rl_length_refuses_to_relearn_a_reward_learned_only_on_another_kind_of_cpu(tmp_path, monkeypatch):
    """`bench rl-length --relearn` on a run whose attempts all ran on another kind of CPU: one line naming both
    kinds, before anything is prepared or learned (its seed would not give the recorded reward here; a check after
    learning costs the hour it saves)."""
    from fakes import write_record

    from bench.core.errors import BenchError
    from bench.run import saved_rewards

    run = tmp_path / "runs/solo-irl/CartPole-v1/quick/seed0-a"
    write_record(run, "solo-irl", stages="reward", diagnostics={"auc_reward_expert_vs_random": 0.9})
    record = json.loads((run / "record.json").read_text())
    record["attempts"] = [{"started_at": "2026-01-01T00:00:00+00:00", "cpu": "another CPU, AVX512"}]
    (run / "record.json").write_text(json.dumps(record))

    def never(*_a, **_k):
        raise AssertionError("prepared or learned a reward it cannot reproduce")
    monkeypatch.setattr(saved_rewards, "prepare", never)
    monkeypatch.setattr(saved_rewards, "relearn_reward", never)
    with pytest.raises(BenchError, match=r"seed0-a: learned on another CPU, AVX512, this is .*: a seed reproduces"):
        saved_rewards.run_on_saved_reward(run, 1024, tmp_path, relearn=True)
    assert not (run / "work").exists()


def test_a_stage_one_only_ablation_learns_f_alone_and_the_report_shows_no_r(tmp_path):
    """`epochs_stage2 = 0` (the noise-level ablations): stage 1 runs, stage 2 makes no step, and the report gives
    the AUC of f with "–" for the untrained r̃, in the per-run table and in the ablation table."""
    from fakes import write_record

    reward, log = _solo(epochs_stage2=0)
    assert log.curves["stage1_loss_d"] and not any(k.startswith("stage2") for k in log.curves)
    assert np.isfinite(reward.state_score(PROBE)).all()
    runs = tmp_path / "runs"
    diag = {"auc_f_expert_vs_random": 0.91, "auc_reward_expert_vs_random": 0.37}
    write_record(runs / "solo-irl/CartPole-v1/quick/seed0-a", "solo-irl", stages="reward", diagnostics=diag,
                 config={"method": {"noise_std": 0.3, "epochs_stage2": 0}})
    write_report(tmp_path, tmp_path / "REPORT.md", budgets=("quick",))
    text = unwrapped((tmp_path / "REPORT.md").read_text())
    row = next(line for line in text.split("## Reward-only runs")[1].splitlines() if "noise_std=0.3" in line)
    assert "| 0.91 | – (stage 1 only) |" in row and "0.37" not in row
    ablation = next(line for line in text.split("## Does solo-irl reproduce?")[1].splitlines()
                    if "noise_std=0.3" in line)
    assert "0.91 / – (stage 1 only) / – (0)" in ablation and "0.37" not in ablation
    # where the ablation's σ stands: the faithful σ of each env in the table, √ of paper B.1's variance
    assert "the faithful σ (paper B.1's N(0, v) read as variance v, so σ = √v): CartPole-v1 0.0316." in text
    from bench.cli import summary_line
    from bench.run.record import RunRecord

    line = summary_line(RunRecord.load(runs / "solo-irl/CartPole-v1/quick/seed0-a"))  # what `bench run` prints
    assert "AUC r̃ – (stage 1 only), AUC f 0.910" in line and "0.37" not in line


def test_the_ablation_table_gives_the_fakes_std_ratio_where_fs_lift_is_largest(tmp_path):
    """Issue 33's third number: per run, the fakes' std ÷ the expert's in the dimension where |f's lift| is
    largest (a negative lift counts by its size), averaged over seeds; not the mean over dims, not dim 0."""
    from fakes import write_record

    runs = tmp_path / "runs"
    for seed, lifts, ratios in ((0, [0.1, -0.9, 0.3], [0.5, 0.80, 0.7]),    # dim 1 by |lift|
                                (1, [0.1, 0.2, 0.6], [0.5, 0.99, 0.90])):  # dim 2
        diag = {"auc_f_expert_vs_random": 0.2, "auc_reward_expert_vs_random": 0.3, "f_lift_by_dim": lifts,
                "f_std_expert_and_random": 2.0, "fake_std_over_expert_std_stage1": ratios}
        write_record(runs / f"solo-irl/CartPole-v1/quick/seed{seed}-a", "solo-irl", seed=seed, stages="reward",
                     diagnostics=diag, config={"method": {"noise_std": 0.3}})
    write_report(tmp_path, tmp_path / "REPORT.md", budgets=("quick",))
    section = unwrapped((tmp_path / "REPORT.md").read_text()).split("## Does solo-irl reproduce?")[1]
    assert "fake÷expert std at f's top dim" in section
    row = next(line for line in section.splitlines() if "noise_std=0.3" in line and line.startswith("| solo-irl"))
    assert "0.20 / 0.30 / 0.85 (0, 1)" in row  # (0.80 + 0.90) / 2


def test_the_weight_decay_table_shows_r_weight_norms_first_to_last_per_variant(tmp_path):
    """LogReg-IRL's ablation rows: r̃'s weight norm per layer at stage 2's first and last logged step, read from
    the run's curves (layer 10 sorts after layer 2 by number), and r̃'s std, per variant, mean over seeds; a seed
    without the log (seed 2) counts for the std only."""
    from fakes import method_config_of, write_record

    runs = tmp_path / "runs"
    mid = (5, 9.0)  # a middle log point: "last" is the last one, not the second
    for seed, decay, std, norms in (
            (0, 0.0, 0.5, {0: [(0, 3.0), mid, (10, 4.0)], 2: [(0, 1.0), mid, (10, 2.0)], 10: [(0, 5.0), mid, (10, 6.0)]}),
            (3, 0.0, 0.1, {0: [(0, 6.0), mid, (10, 8.0)], 2: [(0, 2.0), mid, (10, 4.0)], 10: [(0, 10.0), mid, (10, 12.0)]}),
            (1, 1e-3, 0.0, {0: [(0, 3.0), (10, 0.1)], 2: [(0, 1.0), (10, 0.2)], 10: [(0, 5.0), (10, 0.3)]})):
        run = write_record(runs / f"logreg-irl/CartPole-v1/quick/seed{seed}-a", "logreg-irl", seed=seed,
                           stages="reward", config={"method": method_config_of("logreg-irl", weight_decay=decay)},
                           diagnostics={"auc_f_expert_vs_random": 0.9, "auc_reward_expert_vs_random": 0.6,
                                        "reward_std_expert_and_random": std}).parent
        (run / "curves.json").write_text(json.dumps({f"stage2_r_weight_norm_layer{i}": v for i, v in norms.items()}))
    write_record(runs / "logreg-irl/CartPole-v1/quick/seed2-a", "logreg-irl", seed=2, stages="reward",
                 config={"method": method_config_of("logreg-irl", weight_decay=0.0)},
                 diagnostics={"auc_f_expert_vs_random": 0.9})
    write_report(tmp_path, tmp_path / "REPORT.md", budgets=("quick",))
    section = unwrapped((tmp_path / "REPORT.md").read_text()).split("does the decay, not the data, make r̃ constant?")[1]
    rows = {line.split(" | ")[1]: line for line in section.splitlines() if line.startswith("| logreg-irl |")}
    assert "| 0, 2, 3 | 0.30 | 4.50 → 6.00; 1.50 → 3.00; 7.50 → 9.00 |" in rows["weight_decay=0.0"]  # seeds' means
    assert "| 1 | 0.00 | 3.00 → 0.10; 1.00 → 0.20; 5.00 → 0.30 |" in rows["faithful"]


def test_the_faithful_noise_line_reads_each_envs_spec_as_variances():
    """Paper B.1 gives N(0, v): σ = √v (CartPole 0.001 → 0.0316, Hopper 1e-5 → 0.00316); BipedalWalker's Table 5
    has σ by dimension and two label-noise flags, which a `noise_std` ablation leaves as they are."""
    from bench.report.sections.reproduction import faithful_noise

    line = faithful_noise(["CartPole-v1", "BipedalWalker-v3", "Hopper-v5"])
    assert ("CartPole-v1 0.0316, BipedalWalker-v3 0.01–0.1 by dimension (and label noise on 2 flags, which "
            "`noise_std` leaves as it is), Hopper-v5 0.00316.") in line


def test_what_holds_counts_the_envs_where_a_variant_ranks_states_one_run_per_seed_a_constant_reward_at_chance():
    """The ablation table read out. noisy_input lifts f above chance on both envs where the faithful f is
    inverted, and r̃ on one; a stage-1-only variant trained no r̃. LogReg-IRL's faithful r̃ on CartPole-v1 has a
    grid run (AUC 0.9, made before r̃'s std was logged) and a reward-only run of the same seed whose r̃ is constant
    (std 1e-7, AUC 0.9 by rounding): one run per seed, the constant at chance, so (0.5 + 0.3) / 2 = 0.4 ranks nothing
    — counted twice (0.57) or by its AUC (0.6) it would rank."""
    from fakes import method_config_of, record

    from bench.report.sections.reproduction import what_holds

    def run(method, env, seed, auc_f, auc_r, std=0.5, stages="reward", **changed):
        return record(method, env, seed, stages=stages, config={"method": method_config_of(method, **changed)},
                      diagnostics={"auc_f_expert_vs_random": auc_f, "auc_reward_expert_vs_random": auc_r,
                                   "reward_std_expert_and_random": std})

    runs = [run("solo-irl", "CartPole-v1", 0, 0.2, 0.1), run("solo-irl", "Hopper-v5", 0, 0.3, 0.2),
            run("solo-irl", "CartPole-v1", 0, 0.9, 0.7, fakes="noisy_input"),
            run("solo-irl", "Hopper-v5", 0, 0.8, 0.4, fakes="noisy_input"),
            run("solo-irl", "Hopper-v5", 0, 0.6, 0.9, noise_std=0.3, epochs_stage2=0),
            run("solo-irl", "Hopper-v5", 0, 0.5, 0.5, reward_rule="refined"),  # chance is not ranking
            run("logreg-irl", "CartPole-v1", 0, 1.0, 0.9, std=None, stages="all"),
            run("logreg-irl", "CartPole-v1", 0, 1.0, 0.9, std=1e-7),
            run("logreg-irl", "CartPole-v1", 1, 1.0, 0.3),
            run("logreg-irl", "CartPole-v1", 0, 1.0, 0.8, weight_decay=0.0)]
    lines = {line.split(":")[0]: line for line in what_holds(runs) if line}
    assert lines["- solo-irl, faithful"].endswith("f ranks on 0 of 2 envs; r̃ ranks on 0 of 2 envs.")
    assert lines["- solo-irl, fakes=noisy_input"].endswith(
        "f ranks on 2 of 2 envs (CartPole-v1, Hopper-v5), un-inverts it on CartPole-v1, Hopper-v5; "
        "r̃ ranks on 1 of 2 envs (CartPole-v1), un-inverts it on CartPole-v1.")
    assert lines["- solo-irl, epochs_stage2=0, noise_std=0.3"].endswith(
        "f ranks on 1 of 1 envs (Hopper-v5), un-inverts it on Hopper-v5; r̃ not trained.")
    assert lines["- solo-irl, reward_rule=refined"].endswith("f ranks on 0 of 1 envs; r̃ ranks on 0 of 1 envs.")
    assert lines["- logreg-irl, faithful"].endswith("f ranks on 1 of 1 envs (CartPole-v1); r̃ ranks on 0 of 1 envs.")
    assert lines["- logreg-irl, weight_decay=0.0"].endswith(
        "r̃ ranks on 1 of 1 envs (CartPole-v1), un-inverts it on CartPole-v1.")
    assert lines["solo-irl"].endswith("every env they ran on: none.")
    assert lines["logreg-irl"].endswith("every env they ran on: weight_decay=0.0 (1 envs).")


def test_a_dry_run_names_each_methods_own_learning_work():
    from bench.run.runner import estimate

    rows = estimate(["iq-learn", "constant", "bc"], ["CartPole-v1"], [0], load_budget("quick"))
    work = {r.job: r.work.split(" / ")[0] for r in rows}
    assert work["iq-learn CartPole-v1 seed 0"] == "30,000 gradient steps"  # its `steps`, not an absent `epochs`
    assert work["constant CartPole-v1 seed 0"] == "nothing to learn"
    from bench.run.keys import method_config

    bc_epochs = method_config("bc", load_budget("quick").for_env("CartPole-v1")).epochs
    assert bc_epochs > 0 and work["bc CartPole-v1 seed 0"] == f"{bc_epochs} epochs"
