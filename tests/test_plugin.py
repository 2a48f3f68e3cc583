"""A method added through the `bench.methods` entry point is as first-class as a built-in: it gets every report
section, figure and diagnostic a built-in of the same kind gets, because methods declare what the report needs
(`ReportInfo`) and bench/ names no method."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import pytest
from fakes import unwrapped

import methods
from bench.core.config import load_budget
from bench.report import plots
from bench.report.build import write_report
from bench.run.runner import Grid, run_grid

PLUGIN = textwrap.dedent('''
    from methods.base import ReportInfo
    from methods.solo_irl import SoloIRL


    class PlugSolo(SoloIRL):
        """SOLO-IRL under another name, from outside this repository."""

        name = "plug-solo"
        config_from = "solo-irl"
        description = "a third-party LMDP method"
        report = ReportInfo("lmdp", order=20, generators=True, ambiguities="plug-solo reads Eq. 23 its own way.")
''')


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """A package installed only on sys.path, with its entry point in a dist-info, as pip would leave it."""
    site = tmp_path / "site"
    (site / "plugsolo").mkdir(parents=True)
    (site / "plugsolo" / "__init__.py").write_text(PLUGIN)
    dist = site / "plugsolo-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: plugsolo\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[bench.methods]\nplug-solo = plugsolo:PlugSolo\n")
    # the built-ins, registered once per process, before the plugin is on sys.path: were this the process's first
    # load, it would put the plugin in the real registry, and the next test's plugin beside it
    methods.available()
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setattr(methods, "_REGISTRY", dict(methods._REGISTRY))  # the plugin joins a copy
    monkeypatch.setattr(methods, "_loaded", False)  # so that the entry points are read again
    yield
    sys.modules.pop("plugsolo", None)


def test_an_entry_point_method_gets_every_section_a_builtin_of_its_kind_gets(plugin, tmp_path, monkeypatch):
    assert "plug-solo" in methods.available()
    drawn: dict[str, list] = {}
    for name in ("reward_maps", "rl_curves", "dimension_lifts", "training_dynamics"):
        real = getattr(plots, name)

        def spy(*args, _real=real, _name=name, **kwargs):
            drawn.setdefault(_name, []).append(args)
            return _real(*args, **kwargs)

        monkeypatch.setattr(plots, name, spy)
    results = tmp_path / "results"
    run_grid(Grid(["solo-irl", "plug-solo"], ["CartPole-v1"], [0], load_budget("smoke"), results))
    write_report(results, results / "REPORT.md", budgets=("smoke",))
    text = unwrapped((results / "REPORT.md").read_text())
    for method in ("solo-irl", "plug-solo"):
        assert f"| {method} |" in text.split("### Table 1")[1].split("###")[0]  # Table 1
        assert f"| {method} | CartPole-v1 | 0 |" in text.split("### Reward quality without RL")[1]
    assert set(drawn["reward_maps"][0][0]) == {"solo-irl", "plug-solo"}  # Figs. 4-5: both rewards mapped
    assert set(drawn["rl_curves"][0][0]) == {"solo-irl", "plug-solo"}
    assert {row["score"].split(" ")[0] for row in drawn["dimension_lifts"][0][0].to_dict("records")} >= {
        "solo-irl", "plug-solo"}
    assert {args[1].split(",")[0] for args in drawn["training_dynamics"]} == {"solo-irl", "plug-solo"}  # Figs 6-7
    assert "plug-solo reads Eq. 23 its own way." in text  # its ambiguities, in the deviations section
    assert text.index("| solo-irl |") < text.index("| plug-solo |")  # its declared order


UNSAVED = textwrap.dedent('''
    import numpy as np

    from methods.base import Learned, ReportInfo
    from methods.constant import Constant


    class Halves:
        """A reward held in a closure-free object with no save(): nothing the harness can keep."""

        def reward(self, obs, acts, next_obs):
            return np.full(len(obs), 0.5)


    class PlugUnsaved(Constant):
        name = "plug-unsaved"
        config_from = "constant"
        description = "a third-party method whose reward does not save"
        report = ReportInfo("reward", order=30)

        def fit(self, task, cfg, log, work_dir=None):
            return Learned(reward=Halves())
''')


def test_rl_length_reruns_a_third_party_reward_that_saves_and_refuses_one_that_does_not(plugin, tmp_path):
    from bench.core.errors import BenchError
    from bench.run.saved_rewards import run_on_saved_reward

    site = next(p for p in sys.path if p.endswith("site"))
    (Path(site) / "plugunsaved").mkdir()
    (Path(site) / "plugunsaved" / "__init__.py").write_text(UNSAVED)
    dist = Path(site) / "plugunsaved-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: plugunsaved\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[bench.methods]\nplug-unsaved = plugunsaved:PlugUnsaved\n")
    results = tmp_path / "results"
    records = {r.method: r for r in run_grid(Grid(["plug-solo", "plug-unsaved"], ["CartPole-v1"], [0],
                                             load_budget("smoke"), results))}
    again = run_on_saved_reward(records["plug-solo"].dir, 300, results)
    assert again.stages == "rl" and again.reward_from and again.cost.rl.env_steps >= 300
    with pytest.raises(BenchError, match="is not on this machine"):
        run_on_saved_reward(records["plug-unsaved"].dir, 300, results)
    with pytest.raises(BenchError, match="'plug-unsaved' learns a reward that is not saved"):
        run_on_saved_reward(records["plug-unsaved"].dir, 300, results, relearn=True)
    sys.modules.pop("plugunsaved", None)
