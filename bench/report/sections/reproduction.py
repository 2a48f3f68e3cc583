"""REPORT.md's "Does <method> reproduce?" section, about the paper's own method (`ReportInfo.proposed`).

It leads with the learned reward's quality (AUC between held-out expert and random-policy states), not with the
score; gives the account of the result (templates/reproduction-<method>.md) beside the numbers that test it
(the fakes' dispersion where f decides); shows the reward-only ablations beside the faithful runs and reads out on
how many envs each variant ranks states (`what_holds`); says which of the paper's Table 1 cells survival alone can
explain; and lists every deviation of the runs it reports."""

from __future__ import annotations

import json
import warnings
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from bench.core.envs import BENCHMARK_ENVS, SPECS, LabelNoise, NormalNoise
from bench.core.protocols import protocol_of
from bench.report.fmt import TEMPLATES, template
from bench.report.fmt import fmt as _f
from bench.report.fmt import mean_of as _mean
from bench.report.measures import CONSTANT_REWARD_STD, config_changes, constant_reward, terminated_fraction
from bench.report.records import (
    Report,
    control_method,
    env_order,
    envs_in,
    method_info,
    one_record_per_run,
    proposed_method,
    run_identity,
    variant,
)
from bench.report.settings import budget_deviations
from bench.run.record import RunRecord


def _quality_cell(recs: list[RunRecord], scored: set[int]) -> str:
    if not recs:
        return "–"
    d = [r.diagnostics for r in recs]
    aucs = f"r̃ {_f(_mean([x.auc_reward_expert_vs_random for x in d]))}, f {_f(_mean([x.auc_f_expert_vs_random for x in d]))}"
    at_today = [r.eval.mean for r in recs if r.eval and id(r) in scored]
    if len(at_today) == len(recs):
        return f"{aucs}; score {np.mean(at_today):.2f} (n={len(recs)})"
    score = f"score at today's RL settings {np.mean(at_today):.2f} (n={len(at_today)})" if at_today else (
        "no score at today's RL settings yet")
    return f"{aucs} (n={len(recs)}); {score}"


def quality_table(runs: list[RunRecord], scored: set[int]) -> list[str]:
    """Per budget and protocol (rows) and env: mean over seeds of the AUC of r̃ and of f, then the score of the
    runs in `scored` (those made at today's RL settings: a reward's AUC does not depend on them, its score does)."""
    envs = envs_in(runs)
    by = defaultdict(list)
    for r in runs:
        by[(r.budget, r.protocol, r.env)].append(r)
    rows = sorted({(b, p) for b, p, _ in by})
    lines = ["| budget | protocol | " + " | ".join(envs) + " |", "|---|---|" + "---|" * len(envs)]
    for b, p in rows:
        lines.append(f"| {b} | {p} | " + " | ".join(_quality_cell(by[(b, p, e)], scored) for e in envs) + " |")
    return lines


def rl_verdict_table(runs: list[RunRecord]) -> list[str]:
    """Per scored run (budget, protocol, env, seed): what RL made of the learned reward — the score, how the
    policy's episodes ended, and the γ-return of its evaluation episodes under r̃ beside a held-out expert episode's
    and a random one's. A policy above the expert's γ-return found behaviour the reward pays more for than the
    expert's: the reward's optimum is not the expert, whatever the score."""
    rows = [r for r in runs if r.eval is not None and r.diagnostics.discounted_return_policy is not None
            and r.diagnostics.discounted_return_expert is not None]
    if not rows:
        return []
    lines = ["| budget | protocol | env | seed | score | policy: episodes ended early (mean length) | γ-return "
             "under r̃: policy / expert / random | RL on r̃ |", "|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r.budget, r.protocol, r.env, r.seed)):
        d, ended = r.diagnostics, terminated_fraction(r)
        if d.discounted_return_policy > d.discounted_return_expert:
            verdict = ("pays the policy more than the expert: " + ("by ending its episodes early" if ended > 0.5
                                                                      else "by other behaviour than the expert's"))
        else:
            verdict = "below the expert's: RL did not reach the reward's expert-level return"
        lines.append(f"| {r.budget} | {r.protocol} | {r.env} | {r.seed} | {r.score:.2f} | {ended:.0%} "
                     f"({np.mean(r.eval.lengths):.0f}) | {_f(d.discounted_return_policy)} / "
                     f"{_f(d.discounted_return_expert)} / {_f(d.discounted_return_random)} | {verdict} |")
    return lines


UNDER_DISPERSED = 0.95
"""A fake std ÷ expert std below this counts as under-dispersed (5% less spread than the expert's states)."""


def _lifts(record: RunRecord) -> np.ndarray:
    """f's lift per state dimension in units of f's std over expert and random states."""
    d = record.diagnostics
    return np.asarray(d.f_lift_by_dim) / d.f_std_expert_and_random


def _ratios(record: RunRecord, metric: str) -> np.ndarray:
    """The fakes' std ÷ the expert's per dimension (NaN where a dimension has no spread to compare)."""
    return np.array([np.nan if v is None else v for v in record.diagnostics.metric(metric)], dtype=float)


def top_lift_ratio(record: RunRecord, metric: str | None) -> float | None:
    """The fakes' std ÷ the expert's in the dimension where f's lift is largest: below 1 there, f's ranking is
    what under-dispersed fakes teach it; None where the record lacks either."""
    d = record.diagnostics
    if not (metric and d.f_lift_by_dim and d.f_std_expert_and_random and d.metric(metric)):
        return None
    value = _ratios(record, metric)[int(np.argmax(np.abs(_lifts(record))))]
    return None if np.isnan(value) else float(value)


def mechanism_table(runs: list[RunRecord], metric: str) -> list[str]:
    """Per budget, protocol and env: the two state dimensions where f's lift (the change of f when that dimension
    alone takes random-policy values, in units of f's std) is largest on average over seeds, and the generator's
    fake std ÷ expert std there (mean over seeds)."""
    by = defaultdict(list)
    for r in runs:
        d = r.diagnostics
        if d.f_lift_by_dim and d.f_std_expert_and_random and d.metric(metric):
            by[(r.budget, r.protocol, r.env)].append(r)
    if not by:
        return []
    lines = ["| budget | protocol | env | seeds | top f-lift dims: lift (f std units) → fake std ÷ expert std | "
             "all dims: fake std ÷ expert std, min / median |", "|---|---|---|---|---|---|"]
    under = 0
    for (b, p, e), recs in sorted(by.items(), key=lambda kv: (kv[0][0], kv[0][1], BENCHMARK_ENVS.index(kv[0][2])
                                                                if kv[0][2] in BENCHMARK_ENVS else 99)):
        lifts = np.mean([_lifts(r) for r in recs], axis=0)
        with warnings.catch_warnings():  # a dimension with no spread in any seed stays NaN ("Mean of empty slice")
            warnings.simplefilter("ignore", RuntimeWarning)
            ratio = np.nanmean([_ratios(r, metric) for r in recs], axis=0)
        top = np.argsort(-np.abs(lifts))[:2]
        cells = ", ".join(f"dim {i}: {lifts[i]:+.2f} → {ratio[i]:.2f}" for i in top)
        under += bool(ratio[top[0]] < UNDER_DISPERSED)
        lines.append(f"| {b} | {p} | {e} | {len(recs)} | {cells} | {np.nanmin(ratio):.2f} / {np.nanmedian(ratio):.2f} |")
    return [f"Under-dispersed fakes (ratio below {UNDER_DISPERSED}) in the dimension of largest lift: {under} of "
            f"{len(by)} rows. Where the ratio is near 1 there, the records do not show the mechanism at that "
            "dimension: the inversion is then not explained by the fakes' std alone.", "", *lines]


def one_run_per_seed(runs: list[RunRecord]) -> dict[tuple[str, str, str], list[RunRecord]]:
    """(method, variant, env) → one run per seed. A grid run and a reward-only run of one seed and config learned
    the same reward: the seed counts once, as its reward-only run (the later, with the fuller diagnostics: a grid
    record made before r̃'s std was logged cannot show that its reward is constant)."""
    per_seed = defaultdict(dict)
    for r in sorted(runs, key=lambda r: r.reward_only):  # reward-only last: it replaces the seed's grid run
        per_seed[(r.method, variant(r), r.env)][r.seed] = r
    return {k: [v[s] for s in sorted(v)] for k, v in per_seed.items()}


def ablation_table(runs: list[RunRecord]) -> list[str]:
    """Rows: method and what the run changed (faithful first); columns: envs; cells: AUC of f and of r̃ and the
    fakes' std ÷ the expert's in the dimension of f's largest lift (each run's own), mean over seeds. Full grid runs
    of the faithful config count as its row: their reward is the one a reward-only run of the same config learns, so
    a seed with both counts once (the reward-only run, whose diagnostics are the fuller)."""
    envs = envs_in(runs)
    by = one_run_per_seed(runs)
    rows = sorted({(m, v) for m, v, _ in by}, key=lambda mv: ((method_info(mv[0]).order if method_info(mv[0]) else 999),
                                                              mv[0], mv[1] != "faithful", mv[1]))
    lines = ["| method | changed | " + " | ".join(f"{e}: AUC f / r̃ / fake÷expert std at f's top dim (seeds)"
                                                  for e in envs) + " |",
             "|---|---|" + "---|" * len(envs)]
    for m, v in rows:
        metric = method_info(m).dispersion_metric if method_info(m) else None
        cells = []
        for e in envs:
            recs = by.get((m, v, e), [])
            d = [r.diagnostics for r in recs]
            r_learned = [r.diagnostics.auc_reward_expert_vs_random for r in recs if not r.stage1_only]
            cells.append("–" if not recs else f"{_f(_mean([x.auc_f_expert_vs_random for x in d]))} / "
                         f"{_f(_mean(r_learned)) if r_learned else '– (stage 1 only)'} / "
                         f"{_f(_mean([top_lift_ratio(r, metric) for r in recs]))} "
                         f"({', '.join(str(r.seed) for r in sorted(recs, key=lambda r: r.seed))})")
        lines.append(f"| {m} | {v} | " + " | ".join(cells) + " |")
    return lines


CHANCE = 0.5
"""An AUC above this ranks held-out expert states above random ones: the reward is not inverted there."""


@dataclass(frozen=True)
class _Quality:
    """One variant's reward on one env, mean over seeds: the AUC of f, and of r̃ (None where no run trained r̃),
    a constant r̃ counting as chance whatever order float rounding gives its values."""

    auc_f: float | None
    auc_r: float | None

    def ranks(self, part: str) -> bool | None:
        """Whether f or r̃ ranks expert states above random ones here; None where it was not measured."""
        auc = self.auc_f if part == "f" else self.auc_r
        return None if auc is None else auc > CHANCE


def _quality_by_variant(runs: list[RunRecord]) -> dict[tuple[str, str], dict[str, _Quality]]:
    """(method, variant) → env → its reward's quality over seeds, one run per seed (`one_run_per_seed`)."""
    out = defaultdict(dict)
    for (m, v, e), recs in one_run_per_seed(runs).items():
        out[(m, v)][e] = _Quality(
            _mean([r.diagnostics.auc_f_expert_vs_random for r in recs]),
            _mean([CHANCE if constant_reward(r) else r.diagnostics.auc_reward_expert_vs_random
                   for r in recs if not r.stage1_only]))
    return out


def what_holds(runs: list[RunRecord]) -> list[str]:
    """The ablation table read out: per method and variant, on how many of the envs it ran on f and r̃ rank expert
    states above random ones (mean AUC over seeds above chance; a constant r̃ ranks nothing), and where a
    variant does so while the faithful config does not (it un-inverts the reward there); then, per method, the
    variants whose r̃ ranks on every env they ran on. Made from the table's runs: it cannot say more than they show."""
    quality = _quality_by_variant(runs)
    if not quality:
        return []
    order = sorted(quality, key=lambda mv: ((method_info(mv[0]).order if method_info(mv[0]) else 999), mv[0],
                                            mv[1] != "faithful", mv[1]))
    lines = [f"What holds, read from the table: a reward ranks an env's states where its mean AUC over seeds is "
             f"above {CHANCE}, a constant r̃ (std below {CONSTANT_REWARD_STD:g}) counting as {CHANCE}; a variant "
             "\"un-inverts\" it where the faithful config's does not rank.", ""]
    everywhere = defaultdict(list)
    for m, v in order:
        envs, faithful = quality[(m, v)], quality.get((m, "faithful"), {})
        parts = []
        for part in ("f", "r̃"):
            measured = [e for e in env_order(set(envs)) if envs[e].ranks(part) is not None]
            if not measured:
                parts.append(f"{part} not trained")
                continue
            on = [e for e in measured if envs[e].ranks(part)]
            text = f"{part} ranks on {len(on)} of {len(measured)} envs" + (f" ({', '.join(on)})" if on else "")
            flipped = [e for e in on if e in faithful and faithful[e].ranks(part) is False]
            if v != "faithful" and flipped:
                text += f", un-inverts it on {', '.join(flipped)}"
            parts.append(text)
            if part == "r̃" and on == measured:
                everywhere[m].append(f"{v} ({len(measured)} envs)")
        lines.append(f"- {m}, {v}: " + "; ".join(parts) + ".")
    lines.append("")
    for m in dict.fromkeys(m for m, _ in order):
        lines.append(f"{m}: the variants whose r̃ ranks states on every env they ran on: "
                     f"{', '.join(everywhere[m]) or 'none'}.")
    return lines


def faithful_noise(envs: list[str]) -> str:
    """Each env's faithful noise σ (its spec, paper B.1 / Table 5), in the order given: where the `noise_std`
    ablations' σ, which replaces every Gaussian dimension's, stands against the paper's own."""
    cells = []
    for e in envs:
        sigmas = sorted({round(d.std, 6) for d in SPECS[e].noise.dims if isinstance(d, NormalNoise)})
        labels = sum(isinstance(d, LabelNoise) for d in SPECS[e].noise.dims)
        cell = f"{e} {sigmas[0]:.3g}" if len(sigmas) == 1 else f"{e} {sigmas[0]:.3g}–{sigmas[-1]:.3g} by dimension"
        cells.append(cell + (f" (and label noise on {labels} flags, which `noise_std` leaves as it is)" if labels else ""))
    return ("A `noise_std` row sets σ of every Gaussian dimension of ν; the faithful σ (paper B.1's N(0, v) read as "
            "variance v, so σ = √v): " + ", ".join(cells) + ".") if cells else ""


WEIGHT_NORM_CURVE = "stage2_r_weight_norm_layer"
"""LogReg-IRL's stage-2 log of r̃'s weight norm per Linear layer (methods/logreg_irl.py)."""


def _weight_norms(record: RunRecord) -> list[tuple[float, float]] | None:
    """r̃'s weight norm per layer at stage 2's first and last logged step, from the run's curves.json."""
    path = record.dir / "curves.json" if record.dir else None
    if path is None or not path.exists():
        return None
    curves = json.loads(path.read_text())
    layers = sorted((k for k in curves if k.startswith(WEIGHT_NORM_CURVE) and curves[k]),
                    key=lambda k: int(k.removeprefix(WEIGHT_NORM_CURVE)))
    return [(curves[k][0][1], curves[k][-1][1]) for k in layers] or None


def weight_decay_table(runs: list[RunRecord]) -> list[str]:
    """Per method that logs r̃'s weight norms (LogReg-IRL), variant and env: r̃'s std over held-out expert and
    random states (0: a constant reward) and its weight norm per layer, first → last stage-2 step, mean over the
    seeds that logged it, one run per seed (`one_run_per_seed`). Weight decay pulling every layer to 0 leaves r̃ its last bias: the constant reward of
    the paper-budget run."""
    norms = {id(r): n for r in runs if (n := _weight_norms(r))}
    logged_methods = {r.method for r in runs if id(r) in norms}
    rows = {k: recs for k, recs in one_run_per_seed(runs).items() if k[0] in logged_methods}
    if not rows:
        return []
    lines = ["| method | changed | env | seeds | std of r̃ over expert and random states | r̃'s weight norm per "
             "layer, first → last stage-2 step |", "|---|---|---|---|---|---|"]
    for (m, v, env), recs in sorted(rows.items(), key=lambda kv: (kv[0][0], kv[0][1] != "faithful", kv[0][1:])):
        logged = [norms[id(r)] for r in recs if id(r) in norms]
        cell = "; ".join(f"{a:.2f} → {b:.2f}" for a, b in np.mean(logged, axis=0)) if logged else (
            "– (not logged: made before the log existed)")
        lines.append(f"| {m} | {v} | {env} | {', '.join(str(r.seed) for r in sorted(recs, key=lambda r: r.seed))} | "
                     f"{_f(_mean([r.diagnostics.reward_std_expert_and_random for r in recs]))} | {cell} |")
    return lines


def survival_table(records: list[RunRecord], method: str, survival_control: str | None) -> list[str]:
    """Per env: the paper's score of the method, what survival alone can earn in the true reward, what our
    survival control (a constant +1 reward) scored under the `paper` protocol, and whether the paper's number
    needs a reward with real signal."""
    paper_row = method_info(method).paper_row
    control = defaultdict(list)
    for r in records:
        if r.method == survival_control and protocol_of(r.protocol).as_published and r.sweep is None:
            control[(r.env, r.budget)].append(r.eval.mean)
    lines = [f"| env | paper {paper_row} | survival alone earns at most | {survival_control or 'survival'} "
             "control, protocol `paper` (mean over seeds) | the paper's number |", "|---|---|---|---|---|"]
    for env in BENCHMARK_ENVS:
        paper = SPECS[env].paper_scores.get(paper_row or "")
        if paper is None:
            continue
        ceiling = SPECS[env].survival_return
        ours = "; ".join(f"`{b}` {np.mean(v):.2f} (n={len(v)})" for (e, b), v in sorted(control.items()) if e == env)
        if ceiling is None:
            verdict = "needs real signal: staying alive earns nothing here (the reward is forward progress)"
        elif paper <= ceiling:
            verdict = ("consistent with survival alone: an inverted reward that is positive everywhere earns it by "
                       "keeping the agent alive")
        else:
            verdict = (f"needs more than survival: {paper - ceiling:.2f} beyond what staying alive until the time "
                       "limit pays (forward progress)")
        lines.append(f"| {env} | {paper:.2f} | {_f(ceiling)} | {ours or '–'} | {verdict} |")
    return lines


def _needs_of(method: str) -> frozenset[str]:
    """What a registered method needs (records made before they named it); nothing for one not registered here."""
    from methods import available

    cls = available().get(method)
    return cls.needs if cls is not None else frozenset({"env"})


def offline_learners_table(records: list[RunRecord]) -> list[str]:
    """Per budget × protocol and offline reward learner (a learned reward from the demonstrations alone: no env
    interaction while learning) and env: the reward's AUC (held-out expert vs random states) and the normalised
    score of RL on it, means over seeds. Does a failure of the proposed method's reward belong to it, or to learning
    a reward offline on these envs?"""
    from bench.report import stats

    offline = [r for r in records if r.sweep is None and variant(r) == "faithful"
               and "env" not in (r.needs or _needs_of(r.method))
               and (i := method_info(r.method)) is not None and i.learns_reward
               and r.diagnostics.auc_reward_expert_vs_random is not None]
    if len({r.method for r in offline}) < 2:
        return []
    envs = envs_in(offline)
    lines = ["| budget | protocol | method | " + " | ".join(envs) + " |", "|---|---|---|" + "---|" * len(envs)]
    for b, p in sorted({(r.budget, r.protocol) for r in offline}):
        part = [r for r in records if (r.budget, r.protocol) == (b, p)]
        ends, _ = stats.reference_scores(part)
        for m in sorted({r.method for r in offline if (r.budget, r.protocol) == (b, p)},
                        key=lambda m: (method_info(m).order, m)):
            cells = []
            for e in envs:
                rs = [r for r in offline if (r.budget, r.protocol, r.method, r.env) == (b, p, m, e)]
                auc = _mean([r.diagnostics.auc_reward_expert_vs_random for r in rs])
                scores = [stats.normalise(r.score, ends[e]) for r in rs if e in ends and r.score is not None]
                cells.append("–" if not rs else f"AUC {_f(auc)}, normalised {_f(_mean(scores))} (n={len(rs)})")
            lines.append(f"| {b} | {p} | {m} | " + " | ".join(cells) + " |")
    return lines


def deviation_lines(runs: list[RunRecord]) -> list[str]:
    """Every deviation of each reported run from the paper: its method config against the paper's defaults, its
    budget's pipeline fields for its env against the paper budget's, and its protocol; runs that share all three
    are one line."""
    groups = defaultdict(list)
    for r in runs:
        pipeline = budget_deviations([r.budget], r.env)
        key = (r.method, r.budget, r.protocol, config_changes(r), pipeline[0] if pipeline else "")
        groups[key].append(r)
    lines = []
    for (m, b, p, changes, pipeline), recs in sorted(groups.items()):
        where = ", ".join(sorted({f"{r.env} seed {r.seed}" for r in recs}))
        kind = "reward only" if recs[0].reward_only else "grid"
        lines.append(f"- {m}, `{b}`, protocol `{p}` ({kind}; {where}): method config {changes}"
                     + (f"; {pipeline.removeprefix('- ')}" if pipeline else "; pipeline as the paper")
                     + (f"; protocol `{p}` (not the paper's envs)" if not protocol_of(p).as_published else ""))
    return lines


def render(report: Report) -> list[str]:
    return reproduction_section(report.got.records, report.got.reward_only, control_method("survival"),
                                [r for r, other in report.got.other_settings if other.rl_only])


def reproduction_section(records: list[RunRecord], reward_only: list[RunRecord], survival_control: str | None,
                         rl_elsewhere: list[RunRecord] = ()) -> list[str]:
    """`records`: the runs at today's settings; `rl_elsewhere`: runs at other RL settings only, whose learned
    reward (and its diagnostics) is today's: they count for reward quality, never for a score."""
    method = proposed_method()
    if method is None:
        return []
    info = method_info(method)
    scored = {id(r) for r in records}
    today = {run_identity(r) for r in records}  # a run at today's settings counts before one at other RL settings
    with_rewards = [*records, *one_record_per_run([r for r in rl_elsewhere if run_identity(r) not in today])[0]]
    grid = [r for r in with_rewards if r.method == method and r.sweep is None]
    ours = [r for r in grid if variant(r) == "faithful"]
    if not ours and not reward_only:
        return []
    lmdp = {m for m in {r.method for r in records + reward_only} if (i := method_info(m)) and i.kind == "lmdp"}
    ablations = [r for r in reward_only if r.method in lmdp]
    budgets_of_ablations = {(r.budget, r.protocol) for r in ablations}
    faithful_beside = [r for r in with_rewards if r.method in {a.method for a in ablations} and r.sweep is None
                       and (r.budget, r.protocol) in budgets_of_ablations and variant(r) == "faithful"]
    out = [f"## Does {method} reproduce?", "",
           f"Reward quality first: the ROC-AUC of the faithful {method}'s learned reward r̃ and of its stage-1 logit "
           "f between held-out expert and random-policy states (0.5 = chance, below 0.5 = inverted: random states "
           "scored above the expert's), mean over seeds, then the run's Table 1 score.", "",
           *quality_table(ours, scored), ""]
    if verdicts := rl_verdict_table([r for r in ours if id(r) in scored]):
        out += ["What RL made of the faithful reward, run by run: RL maximises the γ-return under r̃, so where the "
                "policy's exceeds a held-out expert episode's, the reward's optimum is not the expert's behaviour "
                "— a low score is then RL doing its job on a wrong reward, not RL failing.", "", *verdicts, ""]
    if (TEMPLATES / f"reproduction-{method}.md").exists():  # the report's account of the method's result
        out += [template(f"reproduction-{method}"), ""]
    if info.dispersion_metric:
        mech = mechanism_table(ours + [r for r in ablations if r.method == method and variant(r) == "faithful"],
                               info.dispersion_metric)
        if mech:
            out += ["The mechanism, in the faithful runs: where f's score moves most when a dimension takes "
                    "random-policy values, are the generator's fakes less dispersed than the expert's states "
                    "(ratio below 1)?", "", *mech, ""]
    if ablations:
        out += [f"Ablations of the reward (`make ablations`: `bench run --stages reward`, no RL; "
                f"{', '.join(f'`{b}` protocol `{p}`' for b, p in sorted(budgets_of_ablations))}), beside the "
                "faithful grid runs of the same budget and protocol. A variant that lifts the AUC of f above 0.5 "
                "un-inverts the reward where the faithful method inverts it.", "",
                *ablation_table(ablations + faithful_beside), "", *what_holds(ablations + faithful_beside), ""]
        if any("noise_std=" in variant(r) for r in ablations):
            out += [faithful_noise([e for e in envs_in(ablations + faithful_beside) if e in SPECS]), ""]
        if decay := weight_decay_table(ablations + faithful_beside):
            out += ["The reward under weight decay (Adam's L2 term at the paper's 1e-3, decoupled AdamW, or none): "
                    "does the decay, not the data, make r̃ constant?", "", *decay, ""]
    out += [f"Which of the paper's Table 1 cells for {method} survival alone can explain: under the paper's "
            "protocol an episode ends when the agent fails, so a reward that is positive everywhere — inverted or "
            "not — pays for staying alive.", "", *survival_table(records, method, survival_control), ""]
    if offline := offline_learners_table(records):
        out += [f"Is the failure {method}'s own, or that of learning a reward offline? Every reward learner that "
                "sees only the demonstrations (no env interaction while learning), its reward's AUC and what RL "
                "made of it (normalised: expert 1, random 0), mean over seeds:", "", *offline, ""]
    out += [f"Every deviation of the runs above from the paper ({method} and the ablated methods):", "",
            *deviation_lines(ours + ablations), ""]
    return out
