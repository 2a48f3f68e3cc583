"""Which settings a run key holds: the RL settings only where the run trains RL on a reward, so a change of RL
settings reruns exactly the runs it affects."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.core.config import load_budget
from bench.core.envs import get_spec
from bench.run.inputs import Inputs, Job
from bench.run.keys import plan_job


class _Demos:
    def __len__(self) -> int:
        return 2000


def _dir(method: str, protocol: str, stages: str = "all", **rl) -> Path:
    budget = load_budget("quick", {"protocol": protocol, "envs": {"Walker2d-v5": rl}}).for_env("Walker2d-v5")
    inputs = Inputs(get_spec("Walker2d-v5").under(protocol), budget, None, "td3-1000000-seed0", _Demos(),
                    "demos/Walker2d-v5/expert.npz")
    return plan_job(Job(method, "Walker2d-v5", 0), inputs, Path("results"), stages=stages).out


TD3 = {"rl_algo": None, "rl_timesteps": 100_000}
PPO = {"rl_algo": "ppo-normalized", "rl_timesteps": 1_000_000}


@pytest.mark.parametrize("protocol", ["paper", "fixed"])
def test_a_reward_methods_full_run_is_keyed_by_its_rl_settings(protocol):
    assert _dir("solo-irl", protocol, **TD3) != _dir("solo-irl", protocol, **PPO)
    assert _dir("solo-irl", protocol, **PPO) != _dir("solo-irl", protocol, rl_algo="ppo-normalized",
                                                     rl_timesteps=2_000_000)


@pytest.mark.parametrize("protocol", ["paper", "fixed"])
def test_a_reward_only_run_is_not_keyed_by_rl_settings_it_never_uses(protocol):
    assert _dir("solo-irl", protocol, "reward", **TD3) == _dir("solo-irl", protocol, "reward", **PPO)
    assert _dir("solo-irl", protocol, "reward", **PPO) != _dir("solo-irl", protocol, **PPO)


@pytest.mark.parametrize("protocol", ["paper", "fixed"])
@pytest.mark.parametrize("method", ["bc", "gail", "airl"])
def test_a_method_that_returns_a_policy_is_not_keyed_by_rl_settings(protocol, method):
    assert _dir(method, protocol, **TD3) == _dir(method, protocol, **PPO)
    assert _dir("airl-transfer", protocol, **TD3) != _dir("airl-transfer", protocol, **PPO)  # RL on its reward


def _bipedal_dir(method: str, protocol: str = "fixed", **env) -> Path:
    from bench.run.inputs import env_spec

    budget = load_budget("quick", {"protocol": protocol, "envs": {"BipedalWalker-v3": env}}).for_env("BipedalWalker-v3")
    inputs = Inputs(env_spec("BipedalWalker-v3", budget), budget, None, "td3-1000000-seed0", _Demos(),
                    "demos/BipedalWalker-v3/expert.npz")
    return plan_job(Job(method, "BipedalWalker-v3", 0), inputs, Path("results")).out


def test_bootstrapping_bipedalwalkers_absorbing_state_rekeys_exactly_the_runs_whose_rl_it_changes():
    """BipedalWalker absorbs in the env under `fixed`; quick bootstraps it instead (its `absorbing_in_rl`), which
    changes the RL of a reward method and of the ceiling, not a policy method's run or anything under `paper`;
    stepping through the tail (the env's own treatment) keys a run as the runs made before the switch were keyed."""
    for method in ("red", "env-reward", "airl-transfer"):
        assert _bipedal_dir(method) == _bipedal_dir(method, absorbing_in_rl="bootstrapped")
        assert _bipedal_dir(method, absorbing_in_rl="stepped") != _bipedal_dir(method)
        assert _bipedal_dir(method, "paper", absorbing_in_rl="stepped") == _bipedal_dir(method, "paper")
        assert _bipedal_dir(method, "paper", absorbing_in_rl="bootstrapped") == _bipedal_dir(method, "paper")
    for method in ("bc", "gail"):
        assert _bipedal_dir(method, absorbing_in_rl="stepped") == _bipedal_dir(method)
