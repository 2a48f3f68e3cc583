"""The protocols as objects: what each says an episode's end means, how its runs and files are named and whether
the controls' bounds apply; a third protocol is one more object, and the pipeline and the report follow it."""

from __future__ import annotations

import dataclasses

import pytest

from bench.core import protocols
from bench.core.config import load_budget
from bench.core.envs import get_spec
from bench.core.errors import BenchError
from bench.core.protocols import EpisodeProtocol, protocol_of
from bench.report.records import section_of
from bench.run.inputs import _collected_as
from bench.run.keys import _protocol_key


def test_paper_and_fixed_say_what_they_mean():
    paper, fixed = protocol_of("paper"), protocol_of("fixed")
    assert (paper.fixed_horizon, paper.as_published, paper.names_runs, paper.bounds_controls) == (False, True,
                                                                                                  False, False)
    assert (fixed.fixed_horizon, fixed.as_published, fixed.names_runs, fixed.bounds_controls) == (True, False,
                                                                                                  True, True)
    assert section_of("quick", "paper") == "quick" and section_of("quick", "fixed") == "quick-fixed"
    with pytest.raises(BenchError, match="unknown protocol 'seals'"):
        protocol_of("seals")


def test_a_third_protocol_is_one_object_that_keys_names_and_builds_its_runs(monkeypatch):
    """A fixed-horizon protocol of another name: its envs absorb after a fall as `fixed`'s do, its run keys, report
    section and demonstration files carry its name, and the controls' bounds apply to it."""
    seals = EpisodeProtocol("seals", fixed_horizon=True, as_published=False, names_runs=True)
    monkeypatch.setitem(protocols.BY_NAME, "seals", seals)
    spec = get_spec("Hopper-v5").under("seals")
    assert spec.is_fixed_horizon and not spec.ends_early
    env = spec.make()
    env.reset(seed=0)
    lengths = 0
    for _ in range(spec.horizon):  # falls within the horizon, and the episode still lasts all of it
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        lengths += 1
        assert not terminated
        if truncated:
            break
    assert lengths == spec.horizon
    budget = dataclasses.replace(load_budget("quick"), protocol="seals")
    assert _protocol_key(budget, spec)["protocol"] == "seals"
    assert section_of("quick", "seals") == "quick-seals"
    assert _collected_as("random", budget, "CartPole-v1") == "random-seals"
    assert protocol_of("seals").bounds_controls
