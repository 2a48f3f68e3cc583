"""REPORT.md's Findings (every sentence made by a rule; records for which each verdict flips), and the report's
shape: each thing said once, every figure written is referenced, a report of other records never overwrites the
project's, and the defects an independent check found (sweep points in a grid cell, a seed counted twice)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from fakes import record, unwrapped, write_record

from bench.core.envs import SPECS
from bench.report.build import build


def _write(root, method, env, seed, mean, budget="quick", protocol="paper", auc=None, **extra):
    name = f"seed{seed}-{protocol}" + (f"-{extra['stages']}" if "stages" in extra else "")
    if auc is not None:
        extra["diagnostics"] = {"auc_reward_expert_vs_random": auc}
    write_record(root / "runs" / method / env / budget / name, method, env, seed, mean, budget, protocol=protocol,
                 **extra)


def _findings(root, budgets=("quick", "paper")) -> str:
    text = unwrapped(build(root, root / "figures", budgets)[0])
    return text.split("## Findings")[1].split("## How to read")[0]


def _report(root, budgets=("quick", "paper")) -> str:
    return unwrapped(build(root, root / "figures", budgets)[0])


FAILURE_COLUMNS = ("runs below", "by the reward", "pays RL's fall", "pays the ladder's falls too", "constant reward",
                   "by RL", "unattributed")


def _failures(root) -> dict[tuple[str, str], dict[str, str]]:
    """The rows of the report's tables of failed runs: (method, env) → column → cell."""
    text = build(root, root / "figures", ("quick", "paper"))[0]
    rows = {}
    for table in text.split("### Where learned rewards fail")[1:]:
        for line in table.split("\n\n")[1].splitlines()[2:]:
            method, env, *cells = (c.strip() for c in line.strip("|").split("|"))
            rows[(method, env)] = dict(zip(FAILURE_COLUMNS, cells, strict=True))
    return rows


def _grid(root, scores: dict[str, list[float]], env="CartPole-v1", protocol="paper", budget="quick", aucs=None):
    """Expert 100, random 0 on `env`; each method's seeds score the given returns (so normalised = return/100)."""
    for seed in range(max(len(v) for v in scores.values())):
        _write(root, "expert", env, seed, 100.0, budget, protocol)
        _write(root, "random", env, seed, 0.0, budget, protocol)
    for m, returns in scores.items():
        for seed, v in enumerate(returns):
            _write(root, m, env, seed, v, budget, protocol, auc=None if aucs is None else aucs[m][seed])


def test_the_best_method_is_the_one_with_the_highest_iqm_and_flips_with_the_scores(tmp_path):
    _grid(tmp_path / "a", {"bc": [90.0, 92.0, 94.0], "gail": [10.0, 12.0, 14.0]})
    _grid(tmp_path / "b", {"bc": [10.0, 12.0, 14.0], "gail": [90.0, 92.0, 94.0]})
    a, b = _findings(tmp_path / "a"), _findings(tmp_path / "b")
    assert "**bc** 0.92 [0.90, 0.94]; no other method's interval overlaps it" in a
    assert "**gail** 0.92 [0.90, 0.94]; no other method's interval overlaps it" in b


def test_methods_whose_interval_overlaps_the_best_are_named_and_controls_never_win(tmp_path):
    _grid(tmp_path, {"bc": [50.0, 90.0, 95.0], "gail": [40.0, 85.0, 60.0], "red": [0.0, 1.0, 2.0],
                     "env-reward": [100.0, 100.0, 100.0]})
    text = _findings(tmp_path)
    best = next(line for line in text.splitlines() if "Best" in line)
    assert "**bc**" in best and "its interval overlaps gail" in best and "red" not in best
    assert "Controls, not ranked: env-reward." in text  # the best score, and not the best method


def test_a_method_of_one_seed_is_not_separated_and_one_on_fewer_envs_is_named_as_not_compared(tmp_path):
    """bc and iq-learn ran three seeds on both envs, red one seed (far below bc's interval, but with no interval of
    its own), gail only on CartPole. Neither red nor gail may pass for a method bc is separated from: red is said
    to have no interval, gail to be out of the comparison for want of Hopper runs."""
    _grid(tmp_path, {"bc": [90.0, 92.0, 94.0], "iq-learn": [10.0, 12.0, 14.0], "red": [5.0], "gail": [99.0] * 3})
    _grid(tmp_path, {"bc": [90.0, 92.0, 94.0], "iq-learn": [10.0, 12.0, 14.0], "red": [5.0]}, env="Hopper-v5")
    text = _findings(tmp_path)
    assert ("by IQM of normalised scores over CartPole-v1, Hopper-v5 (3 seeds), of the 3 methods that ran on "
            "all of them: **bc** 0.92 [0.91, 0.93]; no other method's interval overlaps it; red 0.05 ran one seed: "
            "not separated (no interval); not compared: gail (no runs on Hopper-v5).") in text


def test_one_seed_gives_no_interval_and_separates_nothing(tmp_path):
    _grid(tmp_path, {"bc": [90.0], "gail": [10.0]})
    assert "**bc** 0.90, from one seed: no interval, so no method is separated from another." in _findings(tmp_path)


def test_the_protocol_ranks_rewards_where_the_seed_resampled_interval_of_rho_is_above_zero(tmp_path):
    """Six learned-reward runs per seed on three seeds. Where a better AUC goes with a better score the protocol
    ranks rewards; where the scores are reversed it does not; the sentence flips with them."""
    methods = ["solo-irl", "logreg-irl", "red", "gail", "airl"]
    aucs = {m: [0.1 + 0.2 * i + 0.01 * s for s in range(3)] for i, m in enumerate(methods)}
    agreeing = {m: [10.0 + 20 * i + s for s in range(3)] for i, m in enumerate(methods)}
    reversed_ = {m: [90.0 - 20 * i + s for s in range(3)] for i, m in enumerate(methods)}
    _grid(tmp_path / "a", agreeing, aucs=aucs)
    _grid(tmp_path / "b", reversed_, aucs=aucs)
    assert "it ranks rewards on CartPole-v1." in _findings(tmp_path / "a")
    assert "it ranks rewards on no env." in _findings(tmp_path / "b")


def test_an_env_of_one_seed_is_undecided_not_unranked(tmp_path):
    """CartPole's runs on three seeds agree with their AUCs; Hopper's, on one seed, agree too but have no interval:
    Findings say the protocol ranks rewards on CartPole and leave Hopper undecided, in both the AUC sentence and
    the which-measure sentence, instead of "not on Hopper"."""
    methods = ["solo-irl", "logreg-irl", "red", "gail", "airl"]
    taus = {m: [-0.8 + 0.4 * i + 0.01 * s for s in range(3)] for i, m in enumerate(methods)}
    for env, seeds in (("CartPole-v1", 3), ("Hopper-v5", 1)):
        for seed in range(seeds):
            _write(tmp_path, "expert", env, seed, 100.0)
            _write(tmp_path, "random", env, seed, 0.0)
            for i, m in enumerate(methods):
                _write(tmp_path, m, env, seed, 10.0 + 20 * i + seed, diagnostics={
                    "auc_reward_expert_vs_random": 0.1 + 0.2 * i + 0.01 * seed, "ladder_tau": taus[m][seed]})
    text = _findings(tmp_path)
    assert "it ranks rewards on CartPole-v1; undecided on Hopper-v5 (no seed-resampled interval yet)." in text
    assert "not on Hopper-v5" not in text
    assert "Hopper-v5 undecided (no seed-resampled interval yet): AUC 1.00 [–] (3 runs, 1 seed), ladder τ" in \
        _report(tmp_path)
    # A second seed with one reward run: two seeds, and still too few runs per seed for an interval (a resample of
    # that seed alone has one run), so still undecided: the rule is the interval, not the number of seeds.
    _write(tmp_path, "expert", "Hopper-v5", 1, 100.0)
    _write(tmp_path, "random", "Hopper-v5", 1, 0.0)
    _write(tmp_path, "red", "Hopper-v5", 1, 80.0, diagnostics={"auc_reward_expert_vs_random": 0.9,
                                                              "ladder_tau": 0.5})
    text = _findings(tmp_path)
    assert "undecided on Hopper-v5 (no seed-resampled interval yet)." in text and "not on Hopper-v5" not in text
    assert "Hopper-v5 undecided (no seed-resampled interval yet): AUC 1.00 [–] (4 runs, 2 seeds)" in _report(tmp_path)


def _solo(root, aucs: dict[str, float], paper_score: float | None):
    """Faithful solo-irl on each env (quick, 3 seeds) with the given reward AUC, and a `paper`-budget CartPole run."""
    for env, auc in aucs.items():
        for seed in range(3):
            _write(root, "solo-irl", env, seed, 10.0, "quick", auc=auc)
    if paper_score is not None:
        _write(root, "solo-irl", "CartPole-v1", 0, paper_score, "paper", auc=max(aucs.values()))


def test_the_reproduction_verdict_flips_with_the_reward_auc_and_with_the_paper_budget_score(tmp_path):
    paper = SPECS["CartPole-v1"].paper_scores  # solo-irl's cell: 449.11, Random 22.50
    good = paper["Random"] + 0.95 * (paper["SOLO-IRL"] - paper["Random"])
    short = paper["Random"] + 0.5 * (paper["SOLO-IRL"] - paper["Random"])
    cases = {"yes": ({"CartPole-v1": 0.9, "Hopper-v5": 0.8}, good),
             "inverted": ({"CartPole-v1": 0.9, "Hopper-v5": 0.2}, good),
             "short": ({"CartPole-v1": 0.9, "Hopper-v5": 0.8}, short),
             "undecided": ({"CartPole-v1": 0.9, "Hopper-v5": 0.8}, None)}
    verdicts = {}
    for name, (aucs, score) in cases.items():
        _solo(tmp_path / name, aucs, score)
        verdicts[name] = _findings(tmp_path / name).split("reproduce?**")[1]
    assert verdicts["yes"].startswith(" **Yes**") and f"CartPole-v1 {good:.2f} against the paper's 449.11" \
        in verdicts["yes"]
    assert verdicts["inverted"].startswith(" **No**") and "at or below chance on Hopper-v5" in verdicts["inverted"]
    assert verdicts["short"].startswith(" **No**") and f"CartPole-v1 {short:.2f}" in verdicts["short"]
    assert verdicts["undecided"].startswith(" **Not yet decided**")
    assert "no `paper`-budget run scored" in verdicts["undecided"]


def _bullets(findings: str) -> list[list[str]]:
    """Findings' list items, each as its wrapped lines (the ranking table and blank lines apart)."""
    items: list[list[str]] = []
    for line in findings.splitlines():
        if line.lstrip().startswith("- "):
            items.append([line])
        elif line.startswith("  ") and items:
            items[-1].append(line)
    return items


def test_findings_are_short_and_open_with_the_verdict_and_the_ranking(tmp_path):
    """Eight methods on two envs under both protocols and six more on one env only (so that the list of methods
    left out of the comparison is long): every Findings bullet wraps to at most 3 lines, and the report's first 40
    lines hold the verdict and a ranking table with every method."""
    methods = ["solo-irl", "logreg-irl", "bc", "red", "gail", "airl", "constant", "env-reward"]
    only_cartpole = ["solo-irl-neg", "solo-irl-norm", "iq-learn", "iq-learn-transfer", "airl-transfer", "bc-imitation"]
    for protocol in ("paper", "fixed"):
        for env in ("CartPole-v1", "BipedalWalker-v3"):
            names = methods + (only_cartpole if env == "CartPole-v1" else [])
            _grid(tmp_path, {m: [10.0 * i + s for s in range(3)] for i, m in enumerate(names)}, env=env,
                  protocol=protocol, aucs={m: [0.05 * i + 0.01 * s for s in range(3)] for i, m in enumerate(names)})
    text = build(tmp_path, tmp_path / "figures")[0]
    findings = text.split("## Findings")[1].split("## How to read")[0]
    bullets = _bullets(findings)
    assert len(bullets) >= 6 and max(len(b) for b in bullets) <= 3, [b for b in bullets if len(b) > 3]
    assert "not compared: solo-irl-neg, solo-irl-norm" in findings
    opening = "\n".join(text.splitlines()[:40])
    assert "Best under budget `quick`, protocol `fixed`, by IQM" in opening and "### Ranking" in opening
    ranked = [line.split("|")[1].strip() for line in opening.split("### Ranking")[1].splitlines()[4:]
              if line.startswith("| ")]
    assert {m.split(" (")[0] for m in ranked} == set(methods + only_cartpole)
    assert ranked.index("bc") < ranked.index("solo-irl-neg")  # over fewer envs: after the methods over both


def _paragraphs(text: str) -> list[str]:
    return [p for p in unwrapped(text).split("\n\n") if not p.startswith(("|", "#", "!["))]


def test_each_explanation_is_said_once_and_no_prose_line_is_long(tmp_path):
    methods = ["solo-irl", "logreg-irl", "bc", "red", "gail", "airl", "constant", "env-reward"]
    parts = [(b, p) for b in ("quick", "paper") for p in ("paper", "fixed")]
    rng = np.random.default_rng(0)
    for budget, protocol in parts:  # each part its own numbers: a repeat is then prose, not data
        _grid(tmp_path, {m: list(rng.uniform(0, 100, 3)) for m in methods}, budget=budget, protocol=protocol,
              aucs={m: list(rng.uniform(0, 1, 3)) for m in methods})
    text = build(tmp_path, tmp_path / "figures")[0]
    assert len(re.findall(r"^## Budget `\w+`, protocol", text, flags=re.M)) == 4
    long = [p for p in _paragraphs(text) if len(p) > 200]
    repeated = {p[:80] for p in long if long.count(p) > 1}
    assert not repeated
    assert not [line for line in text.splitlines() if len(line) > 400 and not line.startswith("|")]


def test_a_sweep_point_never_enters_a_grid_cell_at_other_settings(tmp_path):
    """Grid runs at another expert and, at the same settings, `bench sweep` points: the grid cell is the grid's
    three seeds; each sweep point has its own row."""
    from bench.core.config import load_budget
    from bench.run.keys import shared_settings

    older = {**shared_settings(load_budget("quick"), "Walker2d-v5"), "expert": "an-older-expert"}
    for seed, score in enumerate((10.0, 20.0, 30.0)):
        _write(tmp_path, "solo-irl", "Walker2d-v5", seed, score, config=older)
    for value in (0.01, 0.1):
        write_record(tmp_path / "runs" / "solo-irl" / "Walker2d-v5" / "quick" / f"seed0-sweep{value}", "solo-irl",
                     "Walker2d-v5", 0, 500.0, "quick", protocol="paper", config=older,
                     sweep={"param": "noise_std", "value": value})
    text = unwrapped(build(tmp_path, tmp_path / "figures")[0]).split("## Records at other settings")[1]
    rows = [line for line in text.splitlines() if line.startswith("| quick | paper | Walker2d-v5")]
    grid = [r for r in rows if "| solo-irl |" in r]
    assert len(grid) == 1 and "| 20.00 ± 8.16 (n=3×10) |" in grid[0] and "| 0,1,2 |" in grid[0]
    assert len([r for r in rows if "noise_std" in r and "500.00 (n=1×10)" in r]) == 2


def test_the_ablation_table_counts_a_seed_once_where_a_grid_and_a_reward_only_run_learned_its_reward():
    from bench.report.sections.reproduction import ablation_table

    grid = [record("solo-irl", "CartPole-v1", s, 10.0, diagnostics={"auc_f_expert_vs_random": 0.2,
                                                                    "auc_reward_expert_vs_random": 0.3})
            for s in (0, 1, 2)]
    reward_only = [record("solo-irl", "CartPole-v1", s, 0.0, stages="reward",
                          diagnostics={"auc_f_expert_vs_random": 0.4, "auc_reward_expert_vs_random": 0.5})
                   for s in (0, 1)]
    row = next(line for line in ablation_table(grid + reward_only) if line.startswith("| solo-irl | faithful"))
    # seeds 0 and 1: the reward-only runs (AUC f 0.4); seed 2: the grid run (0.2): mean 0.33, three seeds
    assert "(0, 1, 2)" in row and "0.33 / " in row


def test_every_figure_the_report_writes_is_referenced_and_a_stale_one_is_dropped(tmp_path):
    from bench.report.build import write_report

    _grid(tmp_path, {"bc": [50.0, 60.0, 70.0], "gail": [40.0, 45.0, 60.0]}, protocol="fixed")
    figures = tmp_path / "figures"
    figures.mkdir()
    (figures / "profile-quick-paper-gone.png").write_bytes(b"an earlier report's")
    (figures / "notes.png").write_bytes(b"not the report's")
    write_report(tmp_path, tmp_path / "out" / "REPORT.md", figures)
    text = (tmp_path / "out" / "REPORT.md").read_text()
    written = sorted(p.name for p in figures.glob("*.png"))
    assert "profile-quick-fixed.png" in written and "notes.png" in written
    assert "profile-quick-paper-gone.png" not in written
    referenced = set(re.findall(r"\]\(\.\./figures/([^)]+\.png)\)", text))
    assert referenced == set(written) - {"notes.png"}


def test_the_sections_are_independent_modules_listed_by_build():
    """Sections import shared modules, never each other (import-linter checks it in `make lint`; this checks
    that every module in bench/report/sections/ is listed by build.py, so adding one is one file and one line)."""
    import pkgutil

    from bench.report import build as build_module
    from bench.report import sections

    listed = {m.__name__.rsplit(".", 1)[1] for m in
              (*build_module.OPENING, *build_module.PER_PART, *build_module.CLOSING)}
    assert listed == {m.name for m in pkgutil.iter_modules(sections.__path__)}
    for name in listed:
        module = __import__(f"bench.report.sections.{name}", fromlist=["render"])
        assert callable(module.render)


def test_a_figure_is_drawn_again_only_when_what_it_is_drawn_from_changed(tmp_path, monkeypatch):
    from bench.report import plots
    from bench.report.palette import style

    drawn = []
    save = plots._save
    monkeypatch.setattr(plots, "_save", lambda fig, path: drawn.append(path.name) or save(fig, path))
    taus = np.linspace(0, 1, 5)
    args = (taus, {"bc": np.array([1.0, 0.5, 0.5, 0.2, 0.0])}, {"bc": np.zeros((2, 5))}, {"bc": style("bc")})
    path = tmp_path / "profile.png"
    plots.performance_profile(*args, "a title", path)
    first = path.read_bytes()
    plots.performance_profile(*args, "a title", path)
    assert drawn == ["profile.png"] and path.read_bytes() == first  # the same inputs: not drawn again
    plots.performance_profile(*args, "another title", path)
    assert len(drawn) == 2 and path.read_bytes() != first
    path.write_bytes(first[:100])  # a damaged PNG (or one drawn before the hash was kept) is drawn again
    plots.performance_profile(*args, "another title", path)
    assert len(drawn) == 3


def test_every_method_has_its_own_style_and_controls_are_dashed():
    """11 methods and two reference rows once shared a 10-colour cycle (airl and solo-irl-norm the same blue)."""
    from bench.report.palette import style
    from bench.report.records import REFERENCE_ROWS, method_info
    from methods import available

    names = [*REFERENCE_ROWS, *available()]
    styles = {n: style(n) for n in names}
    assert len(set(styles.values())) == len(names)
    for n in available():
        control = method_info(n).control is not None
        assert (styles[n].linestyle == "--") == control, n


def test_the_weight_decay_table_counts_a_seed_once_too(tmp_path):
    import json

    from bench.report.sections.reproduction import WEIGHT_NORM_CURVE, weight_decay_table

    def run(seed, kind, norm):
        path = write_record(tmp_path / f"seed{seed}-{kind}", "logreg-irl", "CartPole-v1", seed, 10.0,
                            **({"stages": "reward"} if kind == "reward" else {}),
                            diagnostics={"reward_std_expert_and_random": 0.5})
        (path.parent / "curves.json").write_text(json.dumps({f"{WEIGHT_NORM_CURVE}0": [[0, 9.0], [100, norm]]}))
        return RunRecord.model_validate({**json.loads(path.read_text()), "dir": str(path.parent)})

    from bench.run.record import RunRecord

    runs = [run(0, "grid", 1.0), run(1, "grid", 1.0), run(0, "reward", 3.0)]
    row = next(line for line in weight_decay_table(runs) if line.startswith("| logreg-irl | faithful"))
    assert "| 0, 1 |" in row and "9.00 → 2.00" in row  # seed 0's reward-only run (3.0) and seed 1's grid run (1.0)


def test_the_report_counts_the_runs_that_keep_their_learned_reward_and_where_the_others_were_learned(tmp_path):
    """Of four solo-irl runs one keeps its reward; of the three that do not, one ran on an AVX512 machine, one on
    two kinds (resumed elsewhere), one before the CPU was logged: a relearn reproduces a reward only on its kind."""
    def attempts(*cpus):
        return [{"git_commit": "0" * 40, "git_dirty": False, "started_at": "2026-12-20T00:00:00+00:00",
                 **({"cpu": c} if c else {})} for c in cpus]

    _grid(tmp_path, {"bc": [50.0, 60.0]})
    for seed, cpus in enumerate([("AMD EPYC, AVX2",), ("AMD EPYC, AVX512",), ("AMD EPYC, AVX2", "AMD EPYC, AVX512"),
                                 (None,)]):
        _write(tmp_path, "solo-irl", "CartPole-v1", seed, 10.0, attempts=attempts(*cpus))
    (tmp_path / "runs" / "solo-irl" / "CartPole-v1" / "quick" / "seed0-paper" / "reward-fp16.pt").write_bytes(b"x")
    text = build(tmp_path, tmp_path / "figures")[0].split("## Learned rewards kept")[1]
    # bc learns no reward: not counted
    assert "| `quick` | `paper` | 4 | 1 | 3 | AMD EPYC, AVX512 1; not recorded 1; several kinds 1 |" in text


def test_overlap_is_of_the_intervals_not_of_a_point_with_an_interval(tmp_path):
    """red's point (0.38) is far below bc's interval, but red's interval reaches into it (a seed at 0.85): red is
    named as not separated. A rule comparing red's point with bc's interval would leave it out."""
    _grid(tmp_path, {"bc": [80.0, 90.0, 100.0], "red": [10.0, 20.0, 85.0]})
    text = _findings(tmp_path)
    assert "**bc** 0.90 [0.80, 1.00]; its interval overlaps red 0.38 [0.10, 0.85]" in text


def _three_measures(root, tau_sign: float = 1.0, epic_by_seed: float = 0.0, epic_tie: str | None = None):
    """Five learned-reward methods × 3 seeds on CartPole whose scores rise with the method's index: the AUC falls
    with it (runs against the score), ladder τ rises with it (× `tau_sign`), the EPIC distance falls with it (a
    distance that predicts the score; with `epic_by_seed` > 0 it falls with the seed's score too: ρ −1; with
    `epic_tie` that method's seed 1 gets its seed 0's distance, a tie of two runs whose scores differ: ρ −0.99…)."""
    methods = ["solo-irl", "logreg-irl", "red", "gail", "airl"]
    for seed in range(3):
        _write(root, "expert", "CartPole-v1", seed, 100.0)
        _write(root, "random", "CartPole-v1", seed, 0.0)
        for i, m in enumerate(methods):
            write_record(root / "runs" / m / "CartPole-v1" / "quick" / f"seed{seed}-paper", m, "CartPole-v1",
                         seed, 10.0 + 20 * i + seed, "quick", protocol="paper",
                         diagnostics={"auc_reward_expert_vs_random": 0.9 - 0.2 * i + 0.01 * seed,
                                      "ladder_tau": tau_sign * (-0.8 + 0.4 * i + 0.01 * seed),
                                      "ladder_tau_discounted": 0.5,
                                      "epic_distance": 0.9 - 0.2 * i - epic_by_seed * (
                                          0 if m == epic_tie and seed == 1 else seed),
                                      "epic_true_reward_exact": i != 0,
                                      "epic_true_reward_pearson": 0.97})


def test_findings_name_the_measure_that_predicts_the_score_on_its_own_side_of_zero(tmp_path):
    """τ (ρ 1.00) and the EPIC distance (ρ below 0: a distance) both predict the score, the AUC runs against it:
    the finding names τ, the larger on its side. With τ reversed it names EPIC, which a rule that read every ρ as
    'above 0 predicts' would not (tried: it names none there)."""
    _three_measures(tmp_path / "a")
    _three_measures(tmp_path / "b", tau_sign=-1.0)
    a, b = _report(tmp_path / "a"), _report(tmp_path / "b")
    assert "within each env (ρ's seed-resampled interval wholly above 0, below 0 for the EPIC distance): CartPole-v1 " \
           "**ladder τ** 1.00 [" in a and ", beside AUC -" in a
    assert "CartPole-v1 **EPIC distance** -0.9" in b and "ladder τ -1.00" in b
    assert "tied" not in a  # EPIC's -0.95 is below τ's 1.00 on its side


def test_a_measure_whose_rho_prints_as_the_bests_is_named_tied_with_it_not_beside_it(tmp_path):
    """τ's ρ 1.00 and the EPIC distance's −1.00 (on its own side, as large): neither is the better predictor, so
    the finding names both, the AUC beside them. The rule before named τ alone and put EPIC beside it. EPIC ties
    two runs here, so its ρ is −0.99… and only prints as −1.00 (its interval ends at −0.99): a rule that tied only
    exactly equal ρ would put it beside τ (tried: it fails this test)."""
    _three_measures(tmp_path, epic_by_seed=0.001, epic_tie="red")
    text = _report(tmp_path)
    assert "CartPole-v1 **ladder τ** 1.00 [1.00, 1.00] (9 runs, 3 seeds), tied with **EPIC distance** -1.00 " \
           "[-1.00, -0.99]" in text
    assert "beside AUC -0.80" in text and "beside AUC -0.80 [-1.00, -0.80] (9 runs, 3 seeds), EPIC" not in text


def test_the_ladder_and_epic_measures_get_their_own_rank_correlation_and_quality_column(tmp_path):
    """The AUC runs against the score here, ladder τ with it and the EPIC distance against it (a distance: lower is
    better); each gets its own ρ and its own cell, and the per-run table says how close EPIC's true reward is."""
    _three_measures(tmp_path)
    text = unwrapped(build(tmp_path, tmp_path / "figures")[0])
    assert "ρ(EPIC distance, normalised score), pooled: -0.9" in text or \
        "ρ(EPIC distance, normalised score), pooled: -1.0" in text
    assert ", τ -0.79, EPIC 0.90 n=3" in text
    assert "| 0.90 (0.97) |" in text and "| 0.70 (=) |" in text
    assert "ρ(AUC, normalised score), pooled: -" in text  # the AUC runs against the score here
    assert "ρ(ladder τ, normalised score), pooled: 0.9" in text or "ρ(ladder τ, normalised score), pooled: 1.0" in text
    assert "| solo-irl | 0.91 n=3" not in text


def test_a_failed_learned_reward_is_attributed_to_the_reward_or_to_rl_by_its_own_returns(tmp_path):
    """Runs below 0.5 normalised: where the learned reward's γ-return of RL's policy is at least the expert's, the
    reward ranked them wrongly; where below, RL fell short. A passing run, a control and a policy learner are never
    listed; a run without the policy's γ-return is unattributed. Swapping the two γ-returns swaps the verdicts."""
    def grid(root, red_policy, airl_policy):
        for seed in range(2):
            _write(root, "expert", "CartPole-v1", seed, 100.0)
            _write(root, "random", "CartPole-v1", seed, 0.0)
            _write(root, "red", "CartPole-v1", seed, 10.0, diagnostics={
                "discounted_return_policy": red_policy, "discounted_return_expert": 5.0})
            _write(root, "airl-transfer", "CartPole-v1", seed, 20.0, diagnostics={
                "discounted_return_policy": airl_policy, "discounted_return_expert": 5.0})
            _write(root, "logreg-irl", "CartPole-v1", seed, 90.0, diagnostics={  # passes: not listed
                "discounted_return_policy": 9.0, "discounted_return_expert": 5.0})
            _write(root, "constant", "CartPole-v1", seed, 1.0, diagnostics={  # a control: not listed
                "discounted_return_policy": 9.0, "discounted_return_expert": 5.0})
            _write(root, "bc", "CartPole-v1", seed, 1.0)  # learns no reward: not listed
        _write(root, "solo-irl", "CartPole-v1", 0, 1.0)  # no γ-return of the policy

    grid(tmp_path / "a", red_policy=5.0, airl_policy=4.9)
    grid(tmp_path / "b", red_policy=4.9, airl_policy=5.0)
    a, b = _failures(tmp_path / "a"), _failures(tmp_path / "b")
    assert set(a) == {("red", "CartPole-v1"), ("airl-transfer", "CartPole-v1"), ("solo-irl", "CartPole-v1")}
    assert (a[("red", "CartPole-v1")]["by the reward"], a[("red", "CartPole-v1")]["by RL"]) == ("2", "0")
    assert (a[("airl-transfer", "CartPole-v1")]["by the reward"], a[("airl-transfer", "CartPole-v1")]["by RL"]) == \
        ("0", "2")
    assert a[("solo-irl", "CartPole-v1")]["unattributed"] == "1"
    assert b[("red", "CartPole-v1")]["by RL"] == "2" and b[("airl-transfer", "CartPole-v1")]["by the reward"] == "2"
    assert ("fail **by the reward** on 2 runs, **by RL** on 2 runs, unattributed on 1 run ([by method and env]"
            "(#where-learned-rewards-fail-quick-paper))") in _findings(tmp_path / "a")


def test_a_failure_by_the_reward_pays_the_fall_where_rls_terminal_states_earn_more_per_step_than_its_live_ones(
        tmp_path):
    """Hopper under `fixed` (falls bootstrapped, RL's γ 0.99): two failures by the reward, one whose terminal states
    earn r(s_T) = value·(1 − γ)/γ = 0.99·0.01/0.99 = 0.01 per step beside live steps at (5 − 1.98)/100 = 0.0302, and
    one at 2·0.01/0.99 ≈ 0.0202 beside (5 − 4)/100 = 0.01; a failure by RL that pays the fall is not counted.
    Swapping the two tallies swaps which pays the fall; with the bootstrapped values left in the live mean (0.05)
    neither would. r(s_T) is read at RL's own γ from the run key: at γ 0.5 a value of 0.07 is r(s_T) 0.07."""
    from bench.report.measures import terminal_reward_per_step

    def tally(value):
        return {"steps": 100, "absorbing_steps": 0, "reward_sum_live": 5.0, "reward_sum_absorbing": 0.0,
                "terminations": 2, "absorbing_value_sum": 2 * value}

    def grid(root, red_value, airl_value):
        _write(root, "expert", "Hopper-v5", 0, 100.0, protocol="fixed")
        _write(root, "random", "Hopper-v5", 0, 0.0, protocol="fixed")
        for method, value, policy in (("red", red_value, 9.0), ("airl-transfer", airl_value, 9.0),
                                      ("logreg-irl", 2.0, 1.0)):  # logreg-irl fails by RL
            _write(root, method, "Hopper-v5", 0, 10.0, protocol="fixed",
                   diagnostics={"discounted_return_policy": policy, "discounted_return_expert": 5.0},
                   cost={"rl": {"env_steps": 100, "wall_s": 1.0, "tally": tally(value)}})

    grid(tmp_path / "a", red_value=0.99, airl_value=2.0)
    grid(tmp_path / "b", red_value=2.0, airl_value=0.99)
    a, b = _failures(tmp_path / "a"), _failures(tmp_path / "b")
    assert a[("red", "Hopper-v5")]["pays RL's fall"] == "0 of 1" and b[("red", "Hopper-v5")]["pays RL's fall"] == \
        "1 of 1"
    assert a[("airl-transfer", "Hopper-v5")]["pays RL's fall"] == "1 of 1"
    assert a[("logreg-irl", "Hopper-v5")] == {**dict.fromkeys(FAILURE_COLUMNS, "0"), "runs below": "1", "by RL": "1",
                                              "pays RL's fall": "–", "pays the ladder's falls too": "–"}
    assert "**by the reward** on 2 runs (1 of the 2 whose falls RL bootstrapped pay the fall), **by RL** on 1 run" \
        in _findings(tmp_path / "a")
    at_half = record("red", "Hopper-v5", protocol="fixed", config={"rl_hyperparams": {"gamma": 0.5}},
                     cost={"rl": {"env_steps": 100, "wall_s": 1.0, "tally": tally(0.07)}})
    assert terminal_reward_per_step(at_half) == pytest.approx(0.07)


def test_a_constant_learned_reward_is_said_to_ask_for_neither_falling_nor_living(tmp_path):
    """Two failures by the reward on Hopper under `fixed` whose terminal states earn a hair (1e-9) more per step than
    their live ones: red's reward has a spread and pays the fall; logreg-irl's came out constant (spread 1e-7) and
    is named apart as asking for neither, not counted among those that pay it."""
    # r(s_T) = v·0.01/0.99 (RL's γ 0.99) against the live mean (5 − 2v)/100, the bootstrapped values left out
    value = (0.05 + 1e-9) / (0.01 / 0.99 + 0.02)
    tally = {"steps": 100, "absorbing_steps": 0, "reward_sum_live": 5.0, "reward_sum_absorbing": 0.0,
             "terminations": 2, "absorbing_value_sum": 2 * value}
    _write(tmp_path, "expert", "Hopper-v5", 0, 100.0, protocol="fixed")
    _write(tmp_path, "random", "Hopper-v5", 0, 0.0, protocol="fixed")
    for method, spread in (("red", 0.5), ("logreg-irl", 1e-7)):
        _write(tmp_path, method, "Hopper-v5", 0, 10.0, protocol="fixed",
               diagnostics={"discounted_return_policy": 5.0, "discounted_return_expert": 5.0,
                            "reward_std_expert_and_random": spread},
               cost={"rl": {"env_steps": 100, "wall_s": 1.0, "tally": tally}})
    rows = _failures(tmp_path)
    assert rows[("red", "Hopper-v5")]["pays RL's fall"] == "1 of 1" and rows[("red", "Hopper-v5")]["constant reward"] \
        == "0"
    assert rows[("logreg-irl", "Hopper-v5")]["pays RL's fall"] == "–"  # a constant reward asks for neither
    assert rows[("logreg-irl", "Hopper-v5")]["constant reward"] == "1"


def test_of_the_rewards_that_pay_rls_fall_those_that_pay_the_ladders_falls_too_are_told_apart(tmp_path):
    """Two failures by the reward on Hopper under `fixed`, both paying RL's falls (r(s_T) 0.0202 beside 0.01 live
    per step). red's reward pays the ladder's falls 3.0 beside the expert rung's 1.0 live: a measure over the ladder
    can see it; airl-transfer's pays them −2.0: the falls RL found are not the ladder's. Swapping the ladders swaps
    the names; `<` for `>` fails it."""
    tally = {"steps": 100, "absorbing_steps": 0, "reward_sum_live": 5.0, "reward_sum_absorbing": 0.0,
             "terminations": 2, "absorbing_value_sum": 4.0}

    def grid(root, red_fall, airl_fall):
        _write(root, "expert", "Hopper-v5", 0, 100.0, protocol="fixed")
        _write(root, "random", "Hopper-v5", 0, 0.0, protocol="fixed")
        for method, fall in (("red", red_fall), ("airl-transfer", airl_fall)):
            _write(root, method, "Hopper-v5", 0, 10.0, protocol="fixed",
                   diagnostics={"discounted_return_policy": 9.0, "discounted_return_expert": 5.0,
                                "auc_reward_expert_vs_random": 0.9, "ladder_falls": 30,
                                "ladder_fall_reward": fall, "ladder_expert_live_reward": 1.0},
                   cost={"rl": {"env_steps": 100, "wall_s": 1.0, "tally": tally}})

    grid(tmp_path / "a", red_fall=3.0, airl_fall=-2.0)
    grid(tmp_path / "b", red_fall=-2.0, airl_fall=3.0)
    a, b = _failures(tmp_path / "a"), _failures(tmp_path / "b")
    ladder = "pays the ladder's falls too"
    assert (a[("red", "Hopper-v5")][ladder], a[("airl-transfer", "Hopper-v5")][ladder]) == ("1 of 1", "0 of 1")
    assert (b[("red", "Hopper-v5")][ladder], b[("airl-transfer", "Hopper-v5")][ladder]) == ("0 of 1", "1 of 1")
    report = unwrapped(build(tmp_path / "a", tmp_path / "a" / "figures", ("quick",))[0])
    assert "| 3.00 / 1.00 (30 falls) |" in report and "| -2.00 / 1.00 (30 falls) |" in report


def test_an_env_where_every_learned_reward_fails_is_said_to_rank_failures_only(tmp_path):
    """Five learned-reward methods on three seeds, their AUCs rising with their scores on both envs: on CartPole the
    best scores 0.93, on Hopper 0.49 (every run below 0.5). Only Hopper is named, with its best; lifting one Hopper
    run to 0.50 takes it out (a rule on the mean, or on `<=`, fails one of the two)."""
    methods = ["solo-irl", "logreg-irl", "red", "airl-transfer", "iq-learn-transfer"]
    aucs = {m: [0.1 + 0.2 * i + 0.01 * s for s in range(3)] for i, m in enumerate(methods)}

    def grid(root, top):
        _grid(root, {m: [10.0 + 20 * i + s for s in range(3)] for i, m in enumerate(methods)}, aucs=aucs)
        hopper = {m: [1.0 + 10 * i + s for s in range(3)] for i, m in enumerate(methods)}
        hopper["iq-learn-transfer"][2] = top
        _grid(root, hopper, env="Hopper-v5", aucs=aucs)

    grid(tmp_path / "a", 49.0)
    grid(tmp_path / "b", 50.0)
    assert ("it ranks rewards on CartPole-v1, Hopper-v5; on Hopper-v5 (best 0.49) every learned reward scores below "
            "0.5: ρ there orders failures only.") in _findings(tmp_path / "a")
    assert "every learned reward scores below" not in _findings(tmp_path / "b")


def test_methods_over_other_envs_of_the_same_number_are_not_compared(tmp_path):
    """bc and red ran on CartPole and Hopper, gail (the highest scores) on CartPole and BipedalWalker: two envs
    each, but not the same two. The compared set is the one two methods cover; gail is named as lacking Hopper, and
    never best (a rule that compares every method over two envs makes it best)."""
    bc, red, gail = [60.0, 62.0, 64.0], [10.0, 12.0, 14.0], [90.0, 92.0, 94.0]
    _grid(tmp_path, {"bc": bc, "red": red, "gail": gail})
    _grid(tmp_path, {"bc": bc, "red": red}, env="Hopper-v5")
    _grid(tmp_path, {"gail": gail}, env="BipedalWalker-v3")
    text = _findings(tmp_path)
    assert "over CartPole-v1, Hopper-v5 (3 seeds), of the 2 methods that ran on all of them: **bc**" in text
    assert "gail (no runs on Hopper-v5)" in text


def test_the_spread_between_learned_rewards_is_set_against_one_methods_spread_over_seeds(tmp_path):
    """Three learned rewards whose means are 0.11, 0.51 and 0.91 (std 0.40 between them): with seeds 1 point
    apart each method's spread is 0.01; with seeds 40 points apart it is 0.40, as large as the spread between
    methods. Controls and policy learners are left out of both."""
    def grid(root, step):
        _grid(root, {"solo-irl": [11 - step, 11, 11 + step], "logreg-irl": [51 - step, 51, 51 + step],
                     "red": [91 - step, 91, 91 + step], "constant": [0, 50, 100], "bc": [0, 50, 100]})

    grid(tmp_path / "a", 1)
    grid(tmp_path / "b", 40)
    assert "(std): CartPole-v1 0.40 against 0.01: where the two are close" in _findings(tmp_path / "a")
    assert "(std): CartPole-v1 0.40 against 0.40: where the two are close" in _findings(tmp_path / "b")
