"""How good each learned reward is without RL: a summary per method and env (mean AUC over seeds), and the per-run
diagnostics in a collapsed table."""

from __future__ import annotations

from bench.report.fmt import fmt, fmt_significant, mean_of, template
from bench.report.measures import (
    constant_reward,
    policy_ended,
    rl_paid,
)
from bench.report.records import (
    Part,
    Report,
    envs_in,
    main_runs,
    ordered,
    section_key,
)
from bench.run.record import RunRecord

HOW_TO_READ = ("Reward quality without RL", template("quality"))


def render(report: Report, part: Part) -> list[str]:
    runs = [r for r in report.runs(part) if r.diagnostics.auc_reward_expert_vs_random is not None]
    if not runs:
        return []
    return ["### Reward quality without RL", "", *summary(runs), "",
            "<details><summary>Every run's reward diagnostics</summary>", "",
            reward_quality(report.got.records, part.key), "", "</details>", ""]


def summary(runs: list[RunRecord]) -> list[str]:
    """Per method and env: the mean over seeds of the reward's AUC (and f's), with the seeds counted."""
    envs = envs_in(runs)
    lines = ["| method | " + " | ".join(f"{e} AUC r (f), ladder τ, EPIC" for e in envs) + " |",
             "|---|" + "---|" * len(envs)]
    for m in ordered(r.method for r in runs):
        cells = []
        for e in envs:
            rs = [r for r in runs if r.method == m and r.env == e]
            auc = mean_of([r.diagnostics.auc_reward_expert_vs_random for r in rs])
            f = mean_of([r.diagnostics.auc_f_expert_vs_random for r in rs])
            tau = mean_of([r.diagnostics.ladder_tau for r in rs])
            epic = mean_of([r.diagnostics.epic_distance for r in rs])
            cells.append("–" if auc is None else f"{auc:.2f}" + (f" ({f:.2f})" if f is not None else "")
                         + (f", τ {tau:.2f}" if tau is not None else "")
                         + (f", EPIC {epic:.2f}" if epic is not None else "") + f" n={len(rs)}")
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return lines


def epic_cell(d) -> str:
    """EPIC distance, with how close the true reward it compared with is to the env's (see the legend)."""
    if d.epic_true_reward_exact is None:
        return "–"
    written = "=" if d.epic_true_reward_exact else fmt(d.epic_true_reward_pearson)
    return f"{fmt(d.epic_distance)} ({written})"


def ladder_falls_cell(d) -> str:
    """The learned reward of the ladder's terminal states and of the expert rung's live steps, per step, with the
    number of falls ("no falls" where none absorbs; – before it was logged)."""
    if d.ladder_falls is None:
        return "–"
    if not d.ladder_falls:
        return "no falls"
    return f"{fmt(d.ladder_fall_reward)} / {fmt(d.ladder_expert_live_reward)} ({d.ladder_falls} falls)"


def reward_quality(records: list[RunRecord], budget: str) -> str:
    recs = [r for r in main_runs(records) if section_key(r) == budget and r.diagnostics.auc_reward_expert_vs_random is not None]
    if not recs:
        return ""
    lines = ["| method | env | seed | AUC reward | AUC f | mean reward expert | mean reward random | γ-return expert | "
             "γ-return random | γ-return policy | policy terminated (mean length) | RL steps absorbing (reward "
             "per live / absorbing step) | Pearson | Spearman | ρ distance | ladder τ (γ) | EPIC (true r written) | "
             "ladder falls: r(s_T) / expert live |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    rank = {m: i for i, m in enumerate(ordered(r.method for r in recs))}
    for r in sorted(recs, key=lambda r: (rank[r.method], r.env, r.seed)):
        d = r.diagnostics
        lines.append(
            f"| {r.method} | {r.env} | {r.seed} | {fmt(d.auc_reward_expert_vs_random)} | "
            f"{fmt(d.auc_f_expert_vs_random)} | {fmt(d.mean_reward_expert)} | "
            f"{fmt(d.mean_reward_random)} | {fmt(d.discounted_return_expert)} | "
            f"{fmt(d.discounted_return_random)} | {fmt(d.discounted_return_policy)} | "
            f"{policy_ended([r])} | {rl_paid(r)} | "
            f"{fmt(d.pearson_true_reward)} | "
            f"{fmt(d.spearman_true_reward)} | {fmt(d.spearman_reward_distance)} | "
            f"{fmt(d.ladder_tau)} ({fmt(d.ladder_tau_discounted)}) | {epic_cell(d)} | {ladder_falls_cell(d)} |"
        )
    flat = [f"{r.method} on {r.env} seed {r.seed} ({fmt_significant(r.diagnostics.mean_reward_expert)})"
            for r in recs if constant_reward(r)]
    if flat:  # the section is named: the same run of two protocols must not read as one paragraph said twice
        lines += ["", f"Learned rewards that came out constant under budget `{recs[0].budget}`, protocol "
                  f"`{recs[0].protocol}` (the same value on every expert and random state, in brackets): "
                  f"{', '.join(flat)}. A constant reward ranks nothing: where it is positive, RL on it earns what the "
                  "`constant` row earns (survival alone, on an env that ends episodes early); where negative, it "
                  "pays for ending episodes."]
    return "\n".join(lines)
