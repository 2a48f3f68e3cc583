"""Method registry: built-in methods register with `@register`; other packages through the `bench.methods`
entry-point group (`name = "package.module:MethodClass"`), without touching this repository."""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points
from typing import Any

from bench.core.errors import BenchError, comma_list

BUILTIN_MODULES = (
    "methods.bc",
    "methods.solo_irl",
    "methods.logreg_irl",
    "methods.red",
    "methods.constant",
    "methods.env_reward",
    "methods.adversarial",
    "methods.iq_learn",
    "methods.dagger",
    "methods.bc_imitation",
    "methods.dagger_imitation",
)
ENTRY_POINT_GROUP = "bench.methods"

_REGISTRY: dict[str, type] = {}
_loaded = False


def register(cls: type) -> type:
    """Class decorator: add a method to the registry; a duplicate name or an unknown need is an error."""
    from methods.base import NEEDS

    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name:
        raise TypeError(f"{cls.__name__} has no `name`")
    if name in _REGISTRY and _REGISTRY[name] is not cls:
        raise ValueError(f"method '{name}' is registered twice ({_REGISTRY[name].__name__}, {cls.__name__})")
    if getattr(cls, "returns", None) not in ("policy", "reward"):
        raise ValueError(f"method '{name}' must declare returns = 'policy' or 'reward'")
    unknown = set(cls.needs) - set(NEEDS)
    if unknown:
        raise ValueError(f"method '{name}' declares unknown needs {sorted(unknown)}; known: {sorted(NEEDS)}")
    _REGISTRY[name] = cls
    return cls


def _load_all() -> None:
    global _loaded
    if _loaded:
        return
    for module in BUILTIN_MODULES:
        importlib.import_module(module)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        register(ep.load())
    _loaded = True


def available() -> dict[str, type]:
    _load_all()
    return dict(sorted(_REGISTRY.items()))


def get_method(name: str) -> Any:
    methods = available()
    if name not in methods:
        raise BenchError(f"unknown method '{name}' (available: {', '.join(methods)})")
    return methods[name]()


def resolve_methods(arg: str) -> list[str]:
    """`all` or a comma-separated list; every name is checked before anything runs."""
    names = list(available()) if arg.strip() == "all" else comma_list(arg, "--methods")
    if not names:
        raise BenchError("no method given: use --methods all or a comma-separated list (see `bench list`)")
    for name in names:
        get_method(name)
    if len(set(names)) != len(names):
        twice = sorted({x for x in names if names.count(x) > 1})
        raise BenchError(f"--methods names {', '.join(twice)} twice (each method is one set of runs)")
    return names
