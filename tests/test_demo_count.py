"""The demonstration-count axis (`bench run --demos-n N`): the first N episodes exactly, one line for a bad N, a run
key of its own for each N below the file's and today's key at the file's own N, and REPORT.md's "Score against
demonstrations" computed from the records."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fakes import unwrapped, write_record
from typer.testing import CliRunner

from bench.cli import app
from bench.core.demos import Demonstrations
from bench.core.errors import BenchError
from bench.report.build import build

runner = CliRunner()


def _episodes(lengths: list[int]) -> Demonstrations:
    """Episodes whose every observation is its episode's index, so a wrong cut shows."""
    idx = np.repeat(np.arange(len(lengths)), lengths).astype(np.float32)
    obs = np.stack([idx, np.arange(len(idx), dtype=np.float32), idx, idx], axis=1)
    n = len(idx)
    return Demonstrations(obs, obs + 0.5, (idx % 2).astype(np.int64), np.ones(n), np.zeros(n, bool),
                          np.zeros(n, bool), np.array(lengths))


def test_the_first_n_episodes_are_taken_whole_and_in_order():
    demos = _episodes([3, 5, 2, 4])
    two = demos.head(2)
    assert two.n_episodes == 2 and len(two) == 8 and list(two.episode_lengths) == [3, 5]
    np.testing.assert_array_equal(two.obs, demos.obs[:8])
    np.testing.assert_array_equal(two.next_obs[:, 0], [0.5] * 3 + [1.5] * 5)
    assert demos.head(4).n_episodes == 4 and len(demos.head(4)) == len(demos)
    for bad in (0, 5):
        with pytest.raises(BenchError):
            demos.head(bad)


@pytest.mark.parametrize("value, message", [
    ("0", "--demos-n expects at least 1 episode, got 0"),
    ("-3", "--demos-n expects at least 1 episode"),
    ("2.5", "--demos-n expects a whole number of episodes, got '2.5'"),
    ("four", "--demos-n expects a whole number of episodes"),
    ("9", "holds 4 episodes"),
])
def test_a_demo_count_out_of_range_or_not_a_whole_number_is_one_line_and_exit_2(tmp_path, cartpole_demos, value,
                                                                                message):
    path = tmp_path / "demos.npz"
    cartpole_demos.save(path)
    results = tmp_path / "results"
    res = runner.invoke(app, ["run", "--methods", "bc", "--envs", "CartPole-v1", "--budget", "smoke", "--demos",
                              str(path), "--demos-n", value, "--results", str(results)])
    assert res.exit_code == 2, res.output
    assert message in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (results / "runs").exists()


def test_each_demo_count_has_its_own_run_key_and_the_files_own_count_keeps_todays(cartpole_demos):
    from bench.core.config import load_budget
    from bench.core.envs import get_spec
    from bench.run.inputs import Inputs, Job, _first_episodes
    from bench.run.keys import plan_job

    def key(n: int | None) -> str:
        budget = load_budget("quick", {} if n is None else {"demos_n": n})
        demos, kept = _first_episodes(cartpole_demos, budget.demos_n, "demos/x.npz")
        inputs = Inputs(get_spec("CartPole-v1"), budget, None, "ppo-100000-seed0", demos, "demos/x.npz", demos_n=kept)
        return plan_job(Job("bc", "CartPole-v1", 0), inputs, Path("results")).out.name

    assert cartpole_demos.n_episodes == 4
    assert key(4) == key(None)  # every episode: the grid's own run
    assert len({key(1), key(2), key(3), key(None)}) == 4


def _write(root, method: str, seed: int, value: float, n: int | None) -> None:
    config = {"demos_n": n} if n is not None else {}
    name = f"seed{seed}-n{n or 20}"
    write_record(root / "runs" / method / "CartPole-v1" / "quick" / name, method, "CartPole-v1", seed, value,
                 protocol="fixed", config=config, cost={"reward_or_policy_learning": {"env_steps": 0, "wall_s": 360.0},
                                                        "eval": {"wall_s": 0.0}}, demos={"source": "demos/test.npz", "episodes": n or 20,
                                                         "transitions": 500 * (n or 20), "length_mean": 500.0,
                                                         "return_mean": 500.0, "return_std": 0.0})


def test_the_report_plots_score_against_demonstrations_and_says_where_each_method_reaches_09(tmp_path):
    """Expert 100, random 0. bc: 0.2 / 0.6 / 1.0 at N = 1 / 4 / 20; gail: 0.5 / 0.95 / 0.98. bc reaches 0.9 at N =
    20, gail at N = 4; their order flips between N = 4 and N = 20. The N < 20 runs stay out of Table 1."""
    for seed in range(3):
        _write(tmp_path, "expert", seed, 100.0, None)
        _write(tmp_path, "random", seed, 0.0, None)
        for method, values in (("bc", (20.0, 60.0, 100.0)), ("gail", (50.0, 95.0, 98.0))):
            for n, value in zip((1, 4, None), values, strict=True):
                _write(tmp_path, method, seed, value + seed * 0.01, n)
    text = unwrapped(build(tmp_path, tmp_path / "figures", ("quick",))[0])
    section = text.split("## Score against demonstrations")[1].split("\n## ")[0]
    assert "| CartPole-v1: method | N = 1 | N = 4 | N = 20 |" in section
    assert "| bc | 0.20 [" in section and "| gail | 0.50 [" in section
    assert "reaches 0.9 (mean over seeds) bc at N = 20, gail at N = 4." in section
    assert "changes from N = 4 (gail > bc) to N = 20 (bc > gail)." in section
    assert (tmp_path / "figures" / "demos-quick-fixed-CartPole-v1.png").exists()
    assert "The demonstration-count runs of this section (Score against demonstrations), besides: 12 records of this section sum to **1.2 h**" in text
    table1 = text.split("### Table 1")[1].split("###")[0]
    assert "0.20" not in table1 and "20.00" not in table1  # only the grid's own runs there
