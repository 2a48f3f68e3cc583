"""Saved rewards are data: a reward round-trips through `methods.saving` exactly (in float16, to its precision),
loading never unpickles (a crafted pickle that would run code gets one clean error and runs nothing), and saving
refuses what is not plain data."""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest
import torch
from torch import nn

from bench.core.errors import BenchError
from methods.base import load_reward
from methods.lmdp import StateReward
from methods.nets import Standardise, table4_mlp


def _reward() -> StateReward:
    torch.manual_seed(0)
    obs = np.random.default_rng(0).normal(size=(64, 5)).astype(np.float32)
    nets = [nn.Sequential(Standardise.of(obs), table4_mlp(5, 1, 16, (0.3, 0.3, 0.0, 0.0))) for _ in range(3)]
    return StateReward(*nets, gamma=0.9, device=torch.device("cpu"))


def test_a_reward_round_trips_exactly_and_its_half_copy_to_float16(tmp_path):
    reward = _reward()
    obs = np.random.default_rng(1).normal(size=(32, 5)).astype(np.float32)
    reward.save(tmp_path / "r.pt")
    reward.save(tmp_path / "h.pt", half=True)
    full, half = load_reward(tmp_path / "r.pt"), load_reward(tmp_path / "h.pt")
    for name in ("reward", "shaped"):
        want = getattr(reward, name)(obs, None, obs)
        assert np.array_equal(getattr(full, name)(obs, None, obs), want)
        assert np.allclose(getattr(half, name)(obs, None, obs), want, atol=2e-2)
    assert full.gamma == 0.9 and not full.r.training  # plain fields and the eval mode come back as saved
    assert (tmp_path / "h.pt").stat().st_size < (tmp_path / "r.pt").stat().st_size


class _RunsCode:
    def __reduce__(self):
        return os.system, (f"touch {os.environ['SENTINEL']}",)


def test_a_crafted_pickle_gets_one_clean_error_and_runs_nothing(tmp_path, monkeypatch):
    sentinel = tmp_path / "ran"
    monkeypatch.setenv("SENTINEL", str(sentinel))
    crafted = tmp_path / "reward-fp16.pt"
    crafted.write_bytes(pickle.dumps(_RunsCode()))
    torch.save({"spec": _RunsCode(), "tensors": {}}, tmp_path / "torch.pt")
    for path in (crafted, tmp_path / "torch.pt"):
        with pytest.raises(BenchError, match="is not a saved reward of this harness's format"):
            load_reward(path)
    assert not sentinel.exists()


def test_a_description_naming_a_class_outside_the_allowed_packages_is_refused(tmp_path):
    reward = _reward()
    reward.save(tmp_path / "r.pt")
    payload = torch.load(tmp_path / "r.pt", weights_only=True)
    payload["spec"] = payload["spec"].replace("methods.lmdp:StateReward", "os:system")
    torch.save(payload, tmp_path / "evil.pt")
    with pytest.raises(BenchError, match="outside the packages a reward may use"):
        load_reward(tmp_path / "evil.pt")


def test_saving_refuses_what_is_not_plain_data(tmp_path):
    reward = _reward()
    reward.callback = lambda x: x  # a function: no description of it could rebuild it without running code
    with pytest.raises(BenchError, match="cannot save callback safely"):
        reward.save(tmp_path / "r.pt")
    assert not (tmp_path / "r.pt").exists()
