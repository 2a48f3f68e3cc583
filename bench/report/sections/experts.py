"""The experts' score cards, against 95% of the paper's expert, with which budgets use each."""

from __future__ import annotations

from pathlib import Path

from bench.core.config import load_budget
from bench.core.envs import SPECS, get_spec
from bench.core.errors import BenchError
from bench.report.records import REPORTED_BUDGETS, Report
from bench.report.settings import settings_now
from bench.stages.experts import all_score_cards


def render(report: Report) -> list[str]:
    cards = expert_cards(report.results, report.budgets)
    return ["## Experts", "", cards, ""] if cards else []


def _expert_steps(env: str, budgets: tuple[str, ...]) -> set[int]:
    """The expert training steps the budgets give `env` (their own, or the env spec's)."""
    try:
        spec = get_spec(env)
    except BenchError:
        return set()
    return {load_budget(b).for_env(env).expert_timesteps or spec.expert.timesteps for b in budgets}


def expert_cards(results: Path, budgets: tuple[str, ...] = REPORTED_BUDGETS) -> str:
    """The score cards, each against 95% of the paper's expert (issue target) and with how training was resumed
    ('' where no expert of the reported budgets has one). "Episodes at target" counts the evaluation episodes that
    reach it on their own: a mean below the target can be an expert that is good on most starts and fails outright
    on a few."""
    lines = ["| env | algorithm | steps | seed | return (mean ± std) | episodes | ≥ 95% of paper's expert | "
             "episodes at target | selection episodes: mean ± std (n, ended early) | train wall time | "
             "resumed at step | replay buffer refilled at | settings | used by |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in all_score_cards(results):
        used_by = [b for b in budgets if (now := settings_now(b, "paper", c["env"])) and now["expert"] == c["name"]]
        # Listed: the experts a reported budget uses and the candidates it chooses among (its expert steps);
        # another budget's (a smoke expert of 3000 steps) is not this report's.
        if not used_by and c["timesteps"] not in _expert_steps(c["env"], budgets):
            continue
        ev, wall = c["eval"], c.get("train_wall_s")
        paper = SPECS[c["env"]].paper_scores.get("Expert") if c["env"] in SPECS else None
        bar = None if paper is None else 0.95 * paper
        target = "–" if bar is None else f"{'yes' if ev['mean'] >= bar else 'no'} ({bar:.0f})"
        returns = ev.get("returns")
        at_target = "–" if bar is None or not returns else f"{sum(r >= bar for r in returns)}/{len(returns)}"
        refilled = ", ".join(f"{s:,}" for s in c.get("replay_buffer_refilled_at", [])) or "–"
        resumed = f"{c['resumed_at_step']:,}" if c.get("resumed_at_step") else "–"
        sel = c.get("selection")
        selection = (f"{sel['mean']:.2f} ± {sel['std']:.2f} ({sel['n_episodes']}, {len(sel['falls'])})" if sel
                     else "–")
        lines.append(
            f"| {c['env']} | {c['algo']} | {c['timesteps']:,} | {c['seed']} | {ev['mean']:.2f} ± {ev['std']:.2f} "
            f"| {ev['n_episodes']} | {target} | {at_target} | {selection} | {f'{wall:.0f} s' if wall else '–'} "
            f"| {resumed} | {refilled} "
            f"| {c.get('algo_source', '')} | {', '.join(f'`{u}`' for u in used_by) or '–'} |"
        )
    if len(lines) == 2:
        return ""
    return "\n".join(lines) + (
        "\n\n\"Used by\": the budgets whose runs use this expert (their `expert_seed`). Where an env has several "
        "candidates, the one used was chosen by true return on the selection episodes (`bench experts select`: "
        "seeds no demonstration, diagnostic or grid evaluation uses) — legitimate, since the expert is the data "
        "source, not a method under test.")
