"""REPORT.md's "Baselines against published results": the anchors it reads, and the computed sentence that says which
cells are within 0.1 of theirs and what the seeds of the others did."""

from __future__ import annotations

from fakes import unwrapped, write_record

from bench.core.envs import SPECS
from bench.report.build import build
from bench.report.sections.baselines import BASELINES, published_anchors
from methods import available


def _hopper(root, method: str, returns: list[float], upright: list[float] | None = None) -> None:
    for seed, value in enumerate(returns):
        steps = 1000 if upright is None else upright[seed]
        ev = {"n_episodes": 10, "lengths": [1000] * 10, "survival_paid": [steps] * 10}
        write_record(root / "runs" / method / "Hopper-v5" / "quick" / f"seed{seed}-fixed", method, "Hopper-v5", seed,
                     value, "quick", protocol="fixed", eval=ev)


def _section(root) -> str:
    text = unwrapped(build(root, root / "figures", ("quick",))[0])
    return text.split("## Baselines against published results")[1].split("\n## ")[0]


def test_every_anchor_names_a_baseline_and_a_benchmark_env_and_a_normalised_score():
    anchors = published_anchors()
    assert {a.method for a in anchors} <= set(BASELINES) <= set(available())
    assert all(a.env in SPECS and a.protocol in ("fixed", "paper") and -0.5 < a.low <= a.high < 1.5 for a in anchors)
    paper_bc = next(a for a in anchors if (a.method, a.env, a.protocol) == ("bc", "Hopper-v5", "paper"))
    assert abs(paper_bc.low - (3677.99 - 17.87) / (3682.28 - 17.87)) < 1e-9  # by the paper's own Expert and Random


def test_a_cell_within_its_anchor_is_named_and_one_below_it_is_explained_by_its_seeds(tmp_path):
    """Expert 3000, random 0: bc at 0.85 (its fixed-horizon anchor) is within; gail's seed 2 stands the whole episode
    upright earning nothing beyond the healthy bonus, and gail's mean 0.78 is below its 1.00."""
    _hopper(tmp_path, "expert", [3000.0] * 3)
    _hopper(tmp_path, "random", [0.0] * 3, upright=[10, 10, 10])
    _hopper(tmp_path, "bc", [2600.0, 2550.0, 2500.0])
    _hopper(tmp_path, "gail", [3000.0, 3000.0, 1000.0])
    _hopper(tmp_path, "dagger", [900.0] * 3, upright=[200, 200, 200])
    section = _section(tmp_path)
    assert "| bc | Hopper-v5 | 0.85 [" in section
    verdict = section.split("Within 0.1 of their anchor: ")[1]
    within, away = verdict.split("Not: ")
    assert "bc Hopper-v5" in within and "gail" not in within
    assert "gail Hopper-v5 0.78 below 1.00 (seed 2 0.33: stands still" in away
    assert "dagger Hopper-v5 0.30 below 1.01 (seed 0 0.30: falls (upright 200 of 1000 steps)" in away


def test_the_verdict_flips_when_the_seed_below_recovers(tmp_path):
    _hopper(tmp_path, "expert", [3000.0] * 3)
    _hopper(tmp_path, "random", [0.0] * 3, upright=[10, 10, 10])
    _hopper(tmp_path, "gail", [3000.0, 3000.0, 2900.0])
    section = _section(tmp_path)
    assert "Within 0.1 of their anchor: gail Hopper-v5. Every anchored cell is." in section
