from dataclasses import dataclass

import pytest

from bench.core.config import (
    budget_names,
    build_config,
    load_budget,
    not_in_run_key,
    option_added_later,
    parse_set,
    run_key_config,
)
from bench.core.envs import RL_SETUPS, get_spec
from bench.core.errors import BenchError


def test_budgets_exist_and_differ():
    assert budget_names() == ["smoke", "quick", "paper"]
    smoke, paper = load_budget("smoke"), load_budget("paper")
    assert smoke.eval_episodes < paper.eval_episodes == 1000
    assert paper.methods == {}  # the paper budget runs every method at its paper defaults


def test_unknown_budget():
    with pytest.raises(BenchError, match="unknown budget 'huge'"):
        load_budget("huge")


def test_overrides_and_unknown_fields():
    b = load_budget("smoke", parse_set(["eval_episodes=7", "methods.bc.lr=0.5", "envs.Hopper-v5.demo_episodes=2"]))
    assert b.eval_episodes == 7 and b.methods["bc"]["lr"] == 0.5
    assert b.for_env("Hopper-v5").demo_episodes == 2 and b.for_env("CartPole-v1").demo_episodes == b.demo_episodes
    with pytest.raises(BenchError, match="unknown field"):
        load_budget("smoke", {"eval_episodez": 3})
    with pytest.raises(BenchError, match="expects an integer"):
        load_budget("smoke", {"eval_episodes": "many"})


@dataclass(frozen=True)
class _Cfg:
    width: int = 4
    rates: tuple[float, ...] = (0.1,)


def test_build_config_coerces_and_rejects():
    assert build_config(_Cfg, {"rates": [1, 2]}, "t").rates == (1.0, 2.0)
    with pytest.raises(BenchError):
        build_config(_Cfg, {"width": 1.5}, "t")


@dataclass(frozen=True)
class _KeyedCfg:
    width: int = 4
    checkpoint_every: int = not_in_run_key(100)
    fast: bool = option_added_later(False)


def test_run_key_leaves_out_bookkeeping_and_unchanged_new_options():
    assert run_key_config(_KeyedCfg()) == {"width": 4}
    assert run_key_config(_KeyedCfg(checkpoint_every=5)) == {"width": 4}
    assert run_key_config(_KeyedCfg(fast=True)) == {"width": 4, "fast": True}


def test_an_optional_field_keeps_the_placeholder_old_runs_were_keyed_with():
    """SOLO-IRL's noise_std: None ("the env's spec") is written as -1.0, as before it was optional, so committed
    run keys and records stay; -1.0 reads back as None; a negative σ is a clear error, not the env's spec."""
    from bench.core.config import config_dict, load_budget, run_key_config
    from bench.core.errors import BenchError
    from bench.run.keys import method_config

    quick = load_budget("quick")
    cfg = method_config("solo-irl", quick)
    assert cfg.noise_std is None and config_dict(cfg)["noise_std"] == -1.0 == run_key_config(cfg)["noise_std"]
    assert method_config("solo-irl", quick, {"noise_std": -1.0}).noise_std is None
    assert config_dict(method_config("solo-irl", quick, {"noise_std": 0.1}))["noise_std"] == 0.1
    with pytest.raises(BenchError, match="noise_std must be ≥ 0"):
        method_config("solo-irl", quick, {"noise_std": -0.5})


def test_a_named_rl_setup_replaces_the_env_specs_rl_and_takes_only_its_own_algorithms_overrides():
    spec = get_spec("Hopper-v5")
    paper = load_budget("quick", {"rl_hyperparams": {"TD3": {"batch_size": 100}}})
    assert paper.rl_for(spec).algo == "TD3" and paper.rl_for(spec).hyperparams["batch_size"] == 100
    named = load_budget("quick", {"rl_algo": "ppo-normalized",
                                  "rl_hyperparams": {"TD3": {"batch_size": 100}, "PPO": {"n_epochs": 5}}})
    rl = named.rl_for(spec)
    assert rl.algo == "PPO" and rl.normalize and rl.n_envs == RL_SETUPS["ppo-normalized"].n_envs
    assert rl.hyperparams["n_epochs"] == 5 and rl.hyperparams["batch_size"] == 64, "TD3's override is not PPO's"
    with pytest.raises(BenchError, match="unknown RL setup 'nope' \\(choose from ppo-normalized"):
        load_budget("quick", {"envs": {"Hopper-v5": {"rl_algo": "nope"}}})


def test_an_override_outranks_what_the_budgets_env_table_sets_and_an_env_override_outranks_a_top_level_one():
    """quick's Hopper-v5 table sets GAIL's steps and the RL steps; `--set methods.gail.total_timesteps=16384` must
    reach Hopper too, not lose to the env table without a word."""
    quick = load_budget("quick", parse_set(["methods.gail.total_timesteps=16384", "rl_timesteps=5000",
                                            "envs.CartPole-v1.rl_timesteps=7"]))
    hopper = quick.for_env("Hopper-v5")
    assert hopper.method_overrides("gail")["total_timesteps"] == 16384
    assert hopper.method_overrides("gail")["generator"] == "ppo-normalized"  # the rest of the env's table stays
    assert hopper.rl_timesteps == 5000 and hopper.rl_algo == "ppo-normalized" and hopper.expert_seed == 1
    assert quick.for_env("CartPole-v1").rl_timesteps == 7
    assert load_budget("quick").for_env("Hopper-v5").method_overrides("gail")["total_timesteps"] == 2_000_000


def test_an_envs_per_protocol_table_applies_under_its_protocol_only_and_user_overrides_outrank_it():
    """quick's Walker2d-v5 gives GAIL a bootstrapped absorbing state under `fixed` only (the `paper` env has none):
    the `paper` runs keep their config, hence their run keys; a user's override still wins over the table."""
    def gail(overrides, protocol, env="Walker2d-v5"):
        budget = load_budget("quick", {**parse_set(overrides), "protocol": protocol})
        return budget.for_env(env).method_overrides("gail")

    fixed, paper = gail([], "fixed"), gail([], "paper")
    assert fixed["generator_absorbing"] == "bootstrapped" and "generator_absorbing" not in paper
    assert fixed["total_timesteps"] == paper["total_timesteps"] == 2_000_000  # the env's own table still applies
    assert "generator_absorbing" not in gail([], "fixed", env="CartPole-v1")
    assert gail(["methods.gail.generator_absorbing=stepped"], "fixed")["generator_absorbing"] == "stepped"
    assert gail(["envs.Walker2d-v5.methods.gail.generator_absorbing=stepped"], "fixed")["generator_absorbing"] \
        == "stepped"
    assert gail(["envs.Walker2d-v5.protocols.paper.methods.gail.n_epochs=3"], "paper")["n_epochs"] == 3
    # a protocol's table outranks the env's own table (the env table sets total_timesteps), under its protocol only
    steps = ["envs.Walker2d-v5.protocols.fixed.methods.gail.total_timesteps=5"]
    assert gail(steps, "fixed")["total_timesteps"] == 5 and gail(steps, "paper")["total_timesteps"] == 2_000_000
    with pytest.raises(BenchError, match="`protocols` holds one table per protocol"):
        load_budget("quick", parse_set(["envs.Hopper-v5.protocols.sideways.rl_timesteps=5"]))
    with pytest.raises(BenchError, match="`protocols` holds one table per protocol"):
        load_budget("quick", parse_set(["envs.Hopper-v5.protocols.fixed=3"]))
    with pytest.raises(BenchError, match=r"env 'Hopper-v5' \(paper\): field 'rl_timesteps'"):
        load_budget("quick", {"protocol": "fixed", **parse_set(["envs.Hopper-v5.protocols.paper.rl_timesteps=x"])})
