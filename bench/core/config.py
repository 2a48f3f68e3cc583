"""Budgets and method configs: frozen dataclasses built from TOML data, unknown keys rejected.

A budget (`bench/core/budgets.toml`) names how much compute each stage gets; a user file (`--config FILE.toml`) or
`--set key=value` overrides any field. Method configs are frozen dataclasses whose defaults are the paper's
settings; a budget overrides them under `methods.<name>`.
"""

from __future__ import annotations

import dataclasses
import re
import sys
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

from bench.core.envs import AbsorbingInRL, AlgoSpec, EnvSpec, rl_setup
from bench.core.errors import BenchError
from bench.core.protocols import PROTOCOLS, ProtocolName

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

C = TypeVar("C")


@dataclass(frozen=True)
class Budget:
    """How much compute each pipeline stage gets. A field left out (None) takes the env spec's value (the paper's
    settings); a value that makes no sense (0 episodes, negative steps) is rejected when the budget is built."""

    name: str
    description: str = ""
    expert_timesteps: int | None = None
    """Expert training steps; None: the env spec's (expert level)."""
    expert_seed: int = 0
    protocol: ProtocolName = "paper"
    """How episodes end (`bench.core.protocols`): `paper` as the paper ran the envs, `fixed` at the full horizon
    with no termination. `bench run --protocol` sets it."""
    demo_episodes: int = 50
    """Expert demonstration episodes given to every method."""
    demos_n: int | None = None
    """Give each method only the first N episodes of the demonstrations (the same file: N = 4 is a prefix of N = 20;
    the baseline and every other input unchanged); None: all of them. `bench run --demos-n`. In the run key only
    where it leaves episodes out."""
    baseline_episodes: int = 50
    """Uniform-random-policy episodes (LogReg-IRL's baseline trajectories)."""
    eval_episodes: int | None = None
    """Evaluation episodes per policy; None: the env spec's (1000, as in the paper)."""
    rl_timesteps: int | None = None
    """RL steps on a learned reward; None: the env spec's (paper Tables 2–3)."""
    rl_algo: str | None = None
    """A named RL setup for RL on learned rewards (`bench.core.envs.RL_SETUPS`); None: the env spec's (paper
    Tables 2–3)."""
    absorbing_in_rl: AbsorbingInRL | None = None
    """Under `fixed`, on an env that absorbs after its own end: whether RL on a learned reward steps through the
    absorbing tail ("stepped") or ends at the termination with the absorbing state's value bootstrapped
    ("bootstrapped"); None: the env spec's own (`bench.core.envs.AbsorbingInRL`). Set per env
    (`[quick.envs.BipedalWalker-v3]`, or `--set envs.BipedalWalker-v3.absorbing_in_rl=bootstrapped`); it changes
    only the RL, so it enters the run keys of the runs that run RL, and only where it differs from the env's own."""
    expert_hyperparams: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Overrides of the expert's hyperparameters, by algorithm: {"TD3": {"batch_size": 64}}."""
    rl_hyperparams: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Overrides of the RL-on-learned-reward hyperparameters, by algorithm."""
    methods: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    envs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    keep_learned_reward: bool = False
    """Commit each run's learned reward in half precision beside its record (`KEPT_REWARD_FILE`), so that a new
    reward diagnostic never needs it relearned. Not in any run key: it changes what is kept, not what is run."""

    def __post_init__(self) -> None:
        for name in ("expert_timesteps", "eval_episodes", "rl_timesteps", "demo_episodes", "baseline_episodes",
                     "demos_n"):
            value = getattr(self, name)
            if value is not None and value < 1:
                spec = " or left out (the env spec's value)" if name in _SPEC_VALUED else ""
                raise BenchError(f"budget '{self.name}': {name} must be a positive integer{spec}, got {value}")
        if self.rl_algo is not None:
            rl_setup(self.rl_algo)
        if self.expert_seed < 0:
            raise BenchError(f"budget '{self.name}': expert_seed must be non-negative, got {self.expert_seed}")
        for env_id in self.envs:  # an env's overrides are checked when the budget loads, not when the env runs
            for protocol in PROTOCOLS:
                self._for_env(env_id, protocol)

    def for_env(self, env_id: str) -> Budget:
        """This budget with the env's own overrides applied, then those the env sets for this budget's protocol
        (`[quick.envs.Walker2d-v5.protocols.fixed]`: a setting that only one protocol's env can take, such as
        GAIL's bootstrapped absorbing state, which the `paper` env has none of)."""
        return self._for_env(env_id, self.protocol)

    def _for_env(self, env_id: str, protocol: str) -> Budget:
        extra = dict(self.envs.get(env_id, {}))
        by_protocol = extra.pop("protocols", None) or {}
        where = f"budget '{self.name}' env '{env_id}'"
        if (not isinstance(by_protocol, Mapping) or set(by_protocol) - set(PROTOCOLS)
                or not all(isinstance(t, Mapping) for t in by_protocol.values())):
            raise BenchError(f"{where}: `protocols` holds one table per protocol ({', '.join(PROTOCOLS)}), got "
                             f"{by_protocol!r}")
        extra = deep_merge(extra, by_protocol.get(protocol) or {})
        merged = deep_merge({**_as_dict(self), "protocol": protocol}, extra)
        merged["envs"] = {}
        return build_config(Budget, merged, where=where if protocol == self.protocol else f"{where} ({protocol})")

    def rl_for(self, spec: EnvSpec) -> AlgoSpec:
        """RL on learned rewards for `spec`'s env under this budget (already `for_env`): the named setup or the
        spec's paper settings, with the budget's hyperparameter overrides for that algorithm and its steps."""
        algo = (rl_setup(self.rl_algo) if self.rl_algo else spec.rl).with_overrides(self.rl_hyperparams)
        return dataclasses.replace(algo, timesteps=self.rl_timesteps or algo.timesteps)

    def method_overrides(self, method: str) -> Mapping[str, Any]:
        return self.methods.get(method, {})


_SPEC_VALUED = ("expert_timesteps", "eval_episodes", "rl_timesteps")


def _as_dict(budget: Budget) -> dict[str, Any]:
    return {f.name: getattr(budget, f.name) for f in dataclasses.fields(budget)}


def deep_merge(base: Mapping[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in extra.items():
        out[k] = deep_merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
    return out


def read_toml(path: Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise BenchError(f"config file not found: {path}") from None
    except IsADirectoryError:
        raise BenchError(f"config file {path} is a directory: name a .toml file") from None
    except tomllib.TOMLDecodeError as e:
        raise BenchError(f"config file {path} does not parse as TOML: {e}") from None


def parse_set(assignments: list[str]) -> dict[str, Any]:
    """`["methods.bc.lr=1e-3", "eval_episodes=10"]` → a nested dict; values are TOML literals or bare strings."""
    out: dict[str, Any] = {}
    for item in assignments:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise BenchError(f"--set expects key=value, got '{item}'")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        node = out
        *parents, leaf = key.strip().split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return out


def budget_names() -> list[str]:
    return list(_budget_table())


def _budget_table() -> dict[str, Any]:
    text = resources.files("bench.core").joinpath("budgets.toml").read_text()
    return tomllib.loads(text)


def load_budget(name: str, overrides: Mapping[str, Any] | None = None) -> Budget:
    """The named budget with `overrides` (a `--config` file, `--set`s) on top. An override outranks the budget's
    own value for every env: a top-level `methods.gail.total_timesteps` also replaces what the budget's env table
    sets there (the user's value would otherwise lose to `envs.Hopper-v5.methods.gail` without a word), while an
    override under `envs.<id>` is that env's and outranks a top-level one."""
    table = _budget_table()
    if name not in table:
        raise BenchError(f"unknown budget '{name}' (choose from {', '.join(table)})")
    own = dict(table[name])
    top_level = {k: v for k, v in (overrides or {}).items() if k != "envs"}
    users_envs = (overrides or {}).get("envs") or {}
    if isinstance(own.get("envs"), Mapping):
        own["envs"] = {env: _env_table_less(extra, top_level, users_envs.get(env) or {})
                       for env, extra in own["envs"].items()}
    data = deep_merge(own, overrides or {})
    data["name"] = name
    return build_config(Budget, data, where=f"budget '{name}'")


def _env_table_less(table: Mapping[str, Any], top_level: Mapping[str, Any],
                    users_env: Mapping[str, Any]) -> dict[str, Any]:
    """A budget's env table less what the user's overrides set: a top-level override outranks the env table and
    its per-protocol tables; the user's own override of the env outranks the budget's per-protocol tables."""
    out = _without(table, top_level)
    if isinstance(out.get("protocols"), Mapping):
        users = {k: v for k, v in users_env.items() if k != "protocols"}
        out["protocols"] = {p: _without(_without(t, top_level), users) if isinstance(t, Mapping) else t
                            for p, t in out["protocols"].items()}
    return out


def _without(table: Mapping[str, Any], keys: Mapping[str, Any]) -> dict[str, Any]:
    """`table` less every leaf that `keys` also sets (nested tables are pruned leaf by leaf)."""
    out = {}
    for k, v in table.items():
        if k not in keys:
            out[k] = v
        elif isinstance(v, Mapping) and isinstance(keys[k], Mapping):
            out[k] = _without(v, keys[k])
    return out


def build_config(cls: type[C], values: Mapping[str, Any], where: str) -> C:
    """Build a frozen config dataclass from plain data: unknown keys and wrong types are one-line errors."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(values) - names)
    if unknown:
        raise BenchError(f"{where}: unknown field(s) {', '.join(unknown)} (valid: {', '.join(sorted(names))})")
    placeholders = {f.name: f.metadata["none_written_as"] for f in dataclasses.fields(cls)  # type: ignore[arg-type]
                    if "none_written_as" in f.metadata}
    values = {k: None if k in placeholders and v == placeholders[k] else v for k, v in values.items()}
    kwargs = {k: _coerce(v, hints[k], f"{where}: field '{k}'") for k, v in values.items()}
    try:
        built = cls(**kwargs)
    except ValueError as e:  # a config's own check of its values (__post_init__), whose message says more
        raise BenchError(f"{where}: {e}") from None
    for k, v in kwargs.items():
        _check_range(k, v, where)
    return built


POSITIVE_FIELD = re.compile(r"(^|_)(lr|learning_rate|batch_size|hidden|width|latent|dim|n_envs|capacity)(_|$)")
"""Config fields that are sizes or learning rates, by name: each must be > 0 (a learning rate of −1 or a batch of
0 is a config error, said before any work, not a traceback from torch)."""
COUNT_FIELD = re.compile(r"(^|_)(epochs?|steps|timesteps|n_epochs|updates|rounds|every|episodes)(_|$)")
"""Config fields that count, by name: each must be ≥ 0 (0 can mean "none": `epochs_stage2 = 0` is a stage-1-only
ablation, `checkpoint_rounds = 0` no checkpoints)."""


def _check_range(name: str, value: Any, where: str) -> None:
    if not isinstance(value, int | float) or isinstance(value, bool):
        return
    if POSITIVE_FIELD.search(name) and not value > 0:
        raise BenchError(f"{where}: field '{name}' must be > 0, got {value!r}")
    if COUNT_FIELD.search(name) and not value >= 0:
        raise BenchError(f"{where}: field '{name}' must be ≥ 0, got {value!r}")
    if name == "gamma" and not 0 < value <= 1:
        raise BenchError(f"{where}: field 'gamma' must be in (0, 1], got {value!r}")


def _coerce(value: Any, hint: Any, where: str) -> Any:
    origin = typing.get_origin(hint)
    if hint is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        arms = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(arms) == 1:  # Optional: None, or what the one other arm accepts (with its message)
            return None if value is None else _coerce(value, arms[0], where)
        for arm in typing.get_args(hint):
            try:
                return _coerce(value, arm, where)
            except BenchError:
                continue
        raise BenchError(f"{where} expects {hint}, got {value!r}")
    if hint is type(None):
        if value is not None:
            raise BenchError(f"{where} expects nothing, got {value!r}")
        return value
    if origin is typing.Literal:
        if value not in typing.get_args(hint):
            raise BenchError(f"{where} must be one of {typing.get_args(hint)}, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise BenchError(f"{where} expects a list, got {value!r}")
        args = typing.get_args(hint)
        arm = args[0] if args else Any
        return tuple(_coerce(v, arm, where) for v in value)
    if origin in (Mapping, dict) or hint in (dict, Mapping):
        if not isinstance(value, Mapping):
            raise BenchError(f"{where} expects a table, got {value!r}")
        return dict(value)
    if hint is bool:
        if not isinstance(value, bool):
            raise BenchError(f"{where} expects true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise BenchError(f"{where} expects an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise BenchError(f"{where} expects a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise BenchError(f"{where} expects a string, got {value!r}")
        return value
    return value


def config_dict(cfg: Any) -> dict[str, Any]:
    """A config dataclass as JSON-ready data (tuples become lists; see `none_written_as`)."""
    out = dataclasses.asdict(cfg)
    for f in dataclasses.fields(cfg):
        if "none_written_as" in f.metadata and out[f.name] is None:
            out[f.name] = f.metadata["none_written_as"]
    return out


def none_written_as(placeholder: Any) -> Any:
    """An optional field, None by default ("not set": e.g. the env's own value), that runs recorded before it was
    optional wrote as `placeholder`: `config_dict` writes None as the placeholder, so their run keys and records
    stay as they were, and `build_config` reads the placeholder back as None."""
    return field(default=None, metadata={"none_written_as": placeholder})


def not_in_run_key(default: Any) -> Any:
    """A config field that cannot change a result (e.g. how often to checkpoint): left out of the run key, so
    changing it neither reruns nor orphans finished runs."""
    return field(default=default, metadata={"run_key": "never"})


def option_added_later(default: Any) -> Any:
    """A config field added after results were recorded, whose default keeps the old behaviour: it enters the
    run key only when set away from its default, so adding it leaves finished runs where they are."""
    return field(default=default, metadata={"run_key": "if_changed"})


def fields_never_in_run_key(cfg: Any) -> set[str]:
    """The fields declared with `not_in_run_key`: they cannot change a result."""
    return {f.name for f in dataclasses.fields(cfg) if f.metadata.get("run_key") == "never"}


def run_key_config(cfg: Any) -> dict[str, Any]:
    """The part of a config that identifies a run (see `not_in_run_key`, `option_added_later`)."""
    out = config_dict(cfg)
    for name in fields_never_in_run_key(cfg):
        del out[name]
    for f in dataclasses.fields(cfg):
        if f.metadata.get("run_key") == "if_changed" and getattr(cfg, f.name) == f.default:
            del out[f.name]
    return out
