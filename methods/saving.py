"""Learned rewards saved as data: a JSON description of the object (its class, plain fields, the structure of each
network) beside its tensors, in one file that `torch.load(weights_only=True)` reads. Loading rebuilds the object
from the description and never unpickles: it instantiates only classes of the allowed packages (`ALLOWED`), sets
their attributes to plain values and fills their parameters and buffers, so a file somebody shares cannot run code
on the reader's machine.

What it can describe: None, booleans, numbers, strings, lists, tuples and string-keyed dicts of those; tensors
and numpy arrays (stored as tensors); torch devices and dtypes, numpy dtypes; gymnasium `Box` and `Discrete`
spaces; torch modules (their parameters, buffers, children and plain attributes) and plain objects of the allowed
packages. Anything else is refused when saving, with its path in the object.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from bench.core.errors import BenchError

FORMAT = "bench-reward/1"
ALLOWED = ("torch.nn.modules.", "methods.", "imitation.rewards.", "imitation.util.networks")
"""The modules whose classes a saved reward may name: torch's layers, the harness's methods and imitation's
reward networks, and the package of every registered method (`_allowed`: a plugin's reward classes live in its own,
already installed and imported code)."""


def _allowed() -> tuple[str, ...]:
    from methods import available

    plugins = {cls.__module__.split(".")[0] + "." for cls in available().values()}
    return (*ALLOWED, *sorted(plugins), *sorted(p.rstrip(".") for p in plugins))


def _qualname(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def _class(name: str) -> type:
    module, _, qual = name.partition(":")
    if not module.startswith(_allowed()):
        raise BenchError(f"a saved reward names the class {name}, outside the packages a reward may use")
    obj: Any = importlib.import_module(module)
    for part in qual.split("."):
        obj = getattr(obj, part)
    if not isinstance(obj, type):
        raise BenchError(f"a saved reward names {name}, which is not a class")
    return obj


class _Encoder:
    def __init__(self, half: bool) -> None:
        self.half, self.tensors = half, {}

    def tensor(self, t: torch.Tensor, where: str) -> str:
        t = t.detach().cpu()
        if self.half and t.is_floating_point():
            t = t.half()
        self.tensors[where] = t.contiguous()
        return where

    def value(self, v: Any, where: str) -> Any:
        if v is None or isinstance(v, bool | int | float | str):
            return v
        if isinstance(v, np.generic):
            return v.item()
        if isinstance(v, list | tuple):
            return {"list" if isinstance(v, list) else "tuple": [self.value(x, f"{where}.{i}") for i, x in enumerate(v)]}
        if isinstance(v, dict) and all(isinstance(k, str) for k in v):
            return {"dict": {k: self.value(x, f"{where}.{k}") for k, x in v.items()}}
        if isinstance(v, torch.Tensor):
            return {"tensor": self.tensor(v, where)}
        if isinstance(v, np.ndarray):
            return {"ndarray": self.tensor(torch.from_numpy(np.ascontiguousarray(v)), where), "dtype": str(v.dtype)}
        if isinstance(v, torch.device):
            return {"device": str(v)}
        if isinstance(v, torch.dtype):
            return {"torch_dtype": str(v).removeprefix("torch.")}
        if isinstance(v, np.dtype):
            return {"np_dtype": str(v)}
        if isinstance(v, gym.spaces.Box):
            return {"box": {"low": self.value(v.low, f"{where}.low"), "high": self.value(v.high, f"{where}.high"),
                            "dtype": str(v.dtype)}}
        if isinstance(v, gym.spaces.Discrete):
            return {"discrete": {"n": int(v.n), "start": int(v.start)}}
        if isinstance(v, nn.Module):
            return {"module": self.module(v, where)}
        if _qualname(type(v)).startswith(_allowed()) and hasattr(v, "__dict__"):
            return {"object": {"class": _qualname(type(v)),
                               "attrs": {k: self.value(x, f"{where}.{k}") for k, x in vars(v).items()}}}
        raise BenchError(f"cannot save {where} safely: a {type(v).__name__} is not plain data")

    def module(self, m: nn.Module, where: str) -> dict:
        params = {k: None if p is None else {"tensor": self.tensor(p, f"{where}.{k}"), "grad": p.requires_grad}
                  for k, p in m._parameters.items()}
        buffers = {k: None if b is None else self.tensor(b, f"{where}.{k}") for k, b in m._buffers.items()}
        children = {k: None if c is None else self.module(c, f"{where}.{k}") for k, c in m._modules.items()}
        attrs = {k: self.value(x, f"{where}.{k}") for k, x in vars(m).items() if not k.startswith("_")}
        return {"class": _qualname(type(m)), "attrs": attrs, "params": params, "buffers": buffers,
                "children": children, "non_persistent": sorted(m._non_persistent_buffers_set)}


class _Decoder:
    def __init__(self, tensors: dict[str, torch.Tensor]) -> None:
        self.tensors = tensors

    def value(self, v: Any) -> Any:
        if not isinstance(v, dict):
            return v
        (kind, body), *rest = v.items()
        if kind in ("list", "tuple"):
            items = [self.value(x) for x in body]
            return items if kind == "list" else tuple(items)
        if kind == "dict":
            return {k: self.value(x) for k, x in body.items()}
        if kind == "tensor":
            return self.tensors[body].float() if self.tensors[body].dtype == torch.float16 else self.tensors[body]
        if kind == "ndarray":
            return self.tensors[body].numpy().astype(v["dtype"])
        if kind == "device":
            return torch.device(body)
        if kind == "torch_dtype":
            return getattr(torch, body)
        if kind == "np_dtype":
            return np.dtype(body)
        if kind == "box":
            return gym.spaces.Box(self.value(body["low"]), self.value(body["high"]), dtype=np.dtype(body["dtype"]))
        if kind == "discrete":
            return gym.spaces.Discrete(body["n"], start=body["start"])
        if kind == "module":
            return self.module(body)
        if kind == "object":
            obj = object.__new__(_class(body["class"]))
            obj.__dict__.update({k: self.value(x) for k, x in body["attrs"].items()})
            return obj
        raise BenchError(f"a saved reward holds a value of unknown kind '{kind}'")

    def module(self, d: dict) -> nn.Module:
        cls = _class(d["class"])
        if not issubclass(cls, nn.Module):
            raise BenchError(f"a saved reward names {d['class']} as a network, which is not a torch module")
        m = cls.__new__(cls)
        nn.Module.__init__(m)  # the hooks and registries every module has; then its own state, as it was saved
        m.__dict__.update({k: self.value(x) for k, x in d["attrs"].items()})
        for k, p in d["params"].items():
            m._parameters[k] = None if p is None else nn.Parameter(self.value({"tensor": p["tensor"]}),
                                                                   requires_grad=p["grad"])
        for k, b in d["buffers"].items():
            m._buffers[k] = None if b is None else self.value({"tensor": b})
        m._non_persistent_buffers_set = set(d["non_persistent"])
        for k, c in d["children"].items():
            m._modules[k] = None if c is None else self.module(c)
        return m


def save(obj: Any, path: Path, half: bool = False) -> None:
    """`obj` (a reward object) as data in one file; `half`: floating-point tensors in float16."""
    from bench.core.store import atomic_write

    if isinstance(obj, nn.Module):
        raise BenchError("a saved reward is an object holding networks, not a network itself")
    _class(_qualname(type(obj)))  # refuse a class outside the allowed packages now, not when it is read
    enc = _Encoder(half)
    spec = {"format": FORMAT, "class": _qualname(type(obj)),
            "attrs": {k: enc.value(v, k) for k, v in vars(obj).items()}}
    atomic_write(path, lambda tmp: torch.save({"spec": json.dumps(spec), "tensors": enc.tensors}, tmp))


def load(path: Path) -> Any:
    """The object `save` wrote, rebuilt from its description; one clean error for any other file (a pickle of
    code included: `weights_only` refuses to run it)."""
    try:
        payload = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as e:  # noqa: BLE001 - every reason a file is not ours is the same answer
        raise BenchError(f"{path} is not a saved reward of this harness's format ({type(e).__name__}); a reward "
                         "saved before rewards were data is converted by scripts/convert_rewards.py") from None
    if not isinstance(payload, dict) or "spec" not in payload or "tensors" not in payload:
        raise BenchError(f"{path} is not a saved reward of this harness's format")
    spec = json.loads(payload["spec"])
    if spec.get("format") != FORMAT:
        raise BenchError(f"{path}: saved reward format {spec.get('format')!r}, this harness reads {FORMAT}")
    dec = _Decoder(payload["tensors"])
    obj = object.__new__(_class(spec["class"]))
    obj.__dict__.update({k: dec.value(v) for k, v in spec["attrs"].items()})
    return obj
