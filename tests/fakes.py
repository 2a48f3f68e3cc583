"""Hand-made run records for report and statistics tests: every field a real record has, with what a test sets."""

from __future__ import annotations

import json
from pathlib import Path

from bench.run.record import RunRecord


def record_data(method: str, env: str = "CartPole-v1", seed: int = 0, mean: float = 0.0, budget: str = "quick",
                eval: dict | None = None, **fields) -> dict:
    """A record as `record.json` holds it; `eval` updates the evaluation (n_episodes episodes that each return
    `mean` and last 500 steps unless it says otherwise; a reward-only run has none); `fields` replace top-level
    fields."""
    ev = {"mean": mean, "std": 0.0, "n_episodes": 10, "first_seed": 1_000_000, **(eval or {})}
    n = ev["n_episodes"]
    ev = {"returns": [ev["mean"]] * n, "lengths": [500] * n, **ev}
    if fields.get("stages") == "reward":
        ev = None
    config = fields.pop("config", {})
    if fields.get("protocol") == "fixed" and "fixed_env" not in config and (revised := _revised_fixed_env(env)):
        config = {**config, "fixed_env": revised}  # as a run under today's `fixed` keys it
    return {
        "method": method, "env": env, "seed": seed, "budget": budget, "config": config, "expert": "a-test-expert",
        "demos": {"source": "demos/test.npz", "episodes": 1, "transitions": 500, "length_mean": 500.0,
                  "return_mean": 500.0, "return_std": 0.0},
        "cost": {}, "command": ["bench"], "versions": {}, "git_commit": "0" * 40, "eval": ev, **fields,
    }


def _revised_fixed_env(env: str) -> str | None:
    from bench.core.envs import SPECS

    revised = SPECS[env].under("fixed").revised_fixed_env if env in SPECS else None
    return None if revised is None else revised.tag


def record(*args, **kwargs) -> RunRecord:
    return RunRecord.model_validate(record_data(*args, **kwargs))


def write_record(run_dir: Path, *args, **kwargs) -> Path:
    run_dir.mkdir(parents=True)
    path = run_dir / "record.json"
    path.write_text(json.dumps(record_data(*args, **kwargs)))
    return path


def method_config_of(method: str, budget: str = "quick", env: str = "CartPole-v1", **changes) -> dict:
    """The whole method config a record of `budget` on `env` holds (a real record has every field), with
    `changes`: what an ablation's `--set` would make of it."""
    from bench.core.config import config_dict, load_budget
    from bench.core.store import as_written
    from bench.run.keys import method_config

    return as_written(config_dict(method_config(method, load_budget(budget).for_env(env)))) | changes


def unwrapped(text: str) -> str:
    """REPORT.md with its wrapped prose joined again, one paragraph or list item a line (tables and headings as they
    are)."""
    blocks = []
    for block in text.split("\n\n"):
        lines = block.split("\n")
        if lines[0].startswith(("|", "#")) or all(line.startswith("|") for line in lines):
            blocks.append(block)
            continue
        items: list[str] = []
        for line in lines:
            if line.lstrip().startswith("- ") or not items:
                items.append(line)
            else:
                items[-1] += " " + line.strip()
        blocks.append("\n".join(items))
    return "\n\n".join(blocks)
