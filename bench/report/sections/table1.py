"""Table 1 of each budget × protocol beside the paper's, with the two controls' verdicts and the return beyond
survival on the envs that pay a healthy bonus."""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from bench.core.envs import SPECS, get_spec
from bench.core.protocols import protocol_of
from bench.report.fmt import cell, cell_of, template
from bench.report.frame import runs_frame
from bench.report.measures import (
    CONTROL_CEILING,
    RL_FLOOR,
    UPRIGHT_SHARE,
    beyond_survival,
    control_check,
    healthy_reward,
    mean_length,
    upright_steps,
)
from bench.report.records import (
    ORACLE_MARK,
    Part,
    Report,
    control_method,
    envs_in,
    main_runs,
    ordered,
    paper_row,
    queries_expert,
    section_key,
)
from bench.run.record import RunRecord

PROTOCOL_TEXT = {"fixed": template("protocol-fixed"), "paper": template("protocol-paper")}

HOW_TO_READ = ("Table 1", template("table1", protocol_fixed=PROTOCOL_TEXT["fixed"], protocol_paper=PROTOCOL_TEXT["paper"],
                                   CONTROL_CEILING=CONTROL_CEILING, RL_FLOOR=RL_FLOOR))


def render(report: Report, part: Part) -> list[str]:
    return ["### Table 1", "", table1(report.got.records, part.key), ""]


def table1(records: list[RunRecord], budget: str) -> str:
    recs = main_runs([r for r in records if section_key(r) == budget])
    envs = envs_in(recs)
    by = defaultdict(list)
    for r in recs:
        by[(r.method, r.env)].append(r)
    lines = ["| method | " + " | ".join(f"{e} | paper" for e in envs) + " |", "|---|" + "---|---|" * len(envs)]
    frame = runs_frame(recs).groupby(["method", "env"])  # the rows `bench table` exports
    for m in ordered(k[0] for k in by):
        cells = []
        for e in envs:
            paper = SPECS[e].paper_scores.get(paper_row(m) or "") if e in SPECS else None
            runs = frame.get_group((m, e)) if (m, e) in frame.groups else None
            cells += [cell_of(runs.true_return, runs.episodes) if runs is not None else "–",
                      f"{paper:.2f}" if paper is not None else "–"]
        lines.append(f"| {m}{ORACLE_MARK if queries_expert(m) else ''} | " + " | ".join(cells) + " |")
    fixed = any(protocol_of(r.protocol).bounds_controls for r in recs)  # the controls' verdicts apply
    survival_control, ceiling_control = control_method("survival"), control_method("ceiling")
    from bench.report.stats import reference_scores

    ends, _ = reference_scores(recs) if fixed else ({}, {})

    def verdict(control: str, e: str, kind) -> str:
        """Under `fixed`, a control's normalised score against its acceptance bound."""
        if e not in ends:
            return ""
        check = control_check(kind, by[(control, e)], ends[e])
        outside = ", ".join(f"seed {s} at {v:.2f}" for s, v in check.outside)
        return (f", normalised {check.value:.2f}: " + ("holds" if check.holds else "FAILS")
                + (f" (on the mean; alone past the bound: {outside})" if outside else ""))

    survival = [f"{e}: {cell(by[(survival_control, e)])}{verdict(survival_control, e, 'survival')}" for e in envs
                if (fixed or get_spec(e).terminates_early) and by[(survival_control, e)]]
    if survival:
        lines += ["", "Survival control (`constant`; see How to read): " + "; ".join(survival) + "."]
    ceiling = [f"{e}: {cell(by[(ceiling_control, e)])}{verdict(ceiling_control, e, 'ceiling')}"
               for e in envs if by[(ceiling_control, e)]]
    if ceiling:
        lines += ["", "RL-budget ceiling (`env-reward`; see How to read): " + "; ".join(ceiling) + "."]
    beyond = beyond_survival_table(by, envs)
    if beyond:
        lines += ["", "Return beyond survival (see How to read):", "", beyond]
        off_gait = _ceiling_off_the_experts_gait(by, envs, ceiling_control) if fixed else []
        if off_gait:
            lines += ["", "The ceiling's own policy earns its score mostly unhealthy (torso below the healthy height "
                          "or past the healthy angle, as when fallen): " + "; ".join(off_gait) + ". There its score "
                          "says what the RL can earn on the true reward, not that the RL finds the expert's gait."]
    return "\n".join(lines)


def _ceiling_off_the_experts_gait(by: dict, envs: list[str], ceiling_control: str | None) -> list[str]:
    """Envs whose RL-budget ceiling, by the evaluation's summed healthy bonus, is upright on under `UPRIGHT_SHARE`
    of the expert's upright steps, each with both counts."""
    out = []
    for e in envs:
        if healthy_reward(e) is None:
            continue
        ceiling = [r for r in by.get((ceiling_control, e), []) if r.eval.survival_paid is not None]
        expert = [r for r in by.get(("expert", e), []) if r.eval.survival_paid is not None]
        if not ceiling or not expert:
            continue
        up, up_expert = (float(np.mean([upright_steps(r) for r in rs])) for rs in (ceiling, expert))
        if up < UPRIGHT_SHARE * up_expert:
            out.append(f"{e}: upright on {up:.0f} of {mean_length(ceiling):.0f} steps (expert {up_expert:.0f}; "
                       f"n={len(ceiling)} seeds)")
    return out


def beyond_survival_table(by: dict, envs: list[str]) -> str:
    envs = [e for e in envs if healthy_reward(e) is not None]
    if not envs:
        return ""
    lines = ["| method | " + " | ".join(f"{e} beyond survival | steps upright (length)" for e in envs) + " |",
             "|---|" + "---|---|" * len(envs)]
    for m in ordered(k[0] for k in by):
        cells = []
        for e in envs:
            recs = [r for r in by[(m, e)] if beyond_survival(r) is not None]
            steps = f"{np.mean([upright_steps(r) for r in recs]):.0f} ({mean_length(recs):.0f})" if recs else "–"
            cells += [cell(recs, beyond_survival), steps]
        if any(c != "–" for c in cells):
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines) if len(lines) > 2 else ""  # no run to show (e.g. under `fixed`): no empty table
