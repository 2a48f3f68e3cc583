"""The state a checkpoint needs beyond SB3's model.zip for a resumed run to continue the uninterrupted one bit for
bit: every env of a VecEnv stack mid-episode, the per-step state of its wrappers, and the random number streams.

SB3 saves the model (weights, optimiser, `_last_obs`, step counts) but neither the envs nor the RNGs, and its
`load` reseeds the RNGs and resets the envs, so on its own a resumed run restarts every episode from a reset. Here:

- each sub-env is pickled whole (wrappers: TimeLimit's step count, Monitor's episode so far, the protocol's
  absorbing wrappers). A MuJoCo env pickles as its constructor arguments (gymnasium's EzPickle) and so comes back
  at its initial state; its physics (`mj_getState` at `mjSTATE_INTEGRATION`: time, qpos, qvel, act, warm start,
  controls, applied forces) and its `np_random` are saved beside it and put back;
- a VecEnv wrapper keeps between steps what its class lists in `STEP_STATE` (VecNormalize: the running return
  it scales rewards by, and the last raw observation and reward);
- the global RNGs (Python, numpy, torch: SB3 draws actions, minibatches and exploration noise from them) and the
  agent's action space's own generator (TD3's warm-up actions).

Where an env cannot be restored exactly (Box2D's world does not pickle; a wrapper that does not declare its
state), `capture` returns None and the caller resumes as before, from a reset, and records that it did.
"""

from __future__ import annotations

import pickle
import random

import cloudpickle
import numpy as np
import torch
from gymnasium.utils import EzPickle
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper, VecNormalize

STATE_OF = {VecNormalize: ("returns", "old_obs", "old_reward")}
"""The per-step state of VecEnv wrappers that are not the harness's own (those declare `STEP_STATE`); imitation's,
which GAIL's and AIRL's generators step through, are added by `_declared`."""
IMITATION_STATE = {
    "BufferingWrapper": ("_trajectories", "_ep_lens", "_init_reset", "_traj_accum", "_saved_acts", "_timesteps",
                         "n_transitions"),  # the generator's episodes so far, which the discriminator will read
    "RewardVecEnvWrapper": ("_cumulative_rew", "_old_obs", "_actions"),
}
VEC_ENV_STATE = ("_seeds", "_options")
"""DummyVecEnv's own: the seeds of its next reset, which SB3's `load` sets again (`VecEnv.seed`)."""


def resume_label(exact: bool) -> str:
    """How `bench status` names a checkpoint's resume: its envs put back, or reset."""
    return "exact resume" if exact else "envs reset on resume"


def _layers(venv: VecEnv) -> tuple[list[VecEnvWrapper], VecEnv]:
    layers = []
    while isinstance(venv, VecEnvWrapper):
        layers.append(venv)
        venv = venv.venv
    return layers, venv


def _declared(layer: VecEnvWrapper) -> tuple[str, ...] | None:
    cls = type(layer)
    if cls.__module__.startswith("imitation.") and cls.__name__ in IMITATION_STATE:
        return IMITATION_STATE[cls.__name__]
    return getattr(cls, "STEP_STATE", STATE_OF.get(cls))


def _physics(env) -> np.ndarray | None:
    import mujoco
    from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

    u = env.unwrapped
    if not isinstance(u, MujocoEnv):
        return None
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(u.model, spec))
    mujoco.mj_getState(u.model, u.data, state, spec)
    return state


def _set_physics(env, state: np.ndarray) -> None:
    import mujoco

    u = env.unwrapped
    mujoco.mj_setState(u.model, u.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_forward(u.model, u.data)  # the derived quantities (positions of bodies, contacts) of that state


def capture(venv: VecEnv) -> bytes | None:
    """The state of `venv` (a stack of VecEnv wrappers over a DummyVecEnv) as bytes, or None where some part of
    it cannot be restored exactly. Draws no random numbers and leaves the envs as they are."""
    layers, base = _layers(venv)
    if not isinstance(base, DummyVecEnv) or any(_declared(layer) is None for layer in layers):
        return None
    physics = [_physics(env) for env in base.envs]
    if any(p is None and isinstance(env.unwrapped, EzPickle) for p, env in zip(physics, base.envs, strict=True)):
        return None  # it would pickle as its constructor arguments: a fresh env, not this one (Box2D)
    try:
        envs = cloudpickle.dumps(base.envs)
    except Exception:  # an env holding something that does not pickle
        return None
    return pickle.dumps({
        "envs": envs,
        "physics": physics,
        "np_random": [env.unwrapped.np_random if p is not None else None for p, env in zip(physics, base.envs, strict=True)],
        "vec_env": {name: getattr(base, name) for name in VEC_ENV_STATE},
        "stack": [type(layer).__qualname__ for layer in layers],
        "layers": [{name: getattr(layer, name) for name in _declared(layer)} for layer in layers],
    })


def restore(venv: VecEnv, blob: bytes) -> bool:
    """Put the state `capture` took back into `venv`; False (and `venv` untouched) where `venv` is not an env stack
    built as the captured one was, or the saved envs no longer load (code changed under a killed run)."""
    layers, base = _layers(venv)
    try:
        state = pickle.loads(blob)
        if ([type(layer).__qualname__ for layer in layers] != state["stack"] or not isinstance(base, DummyVecEnv)
                or base.num_envs != len(state["physics"])):
            return False
        envs = pickle.loads(state["envs"])
        for env, physics, generator in zip(envs, state["physics"], state["np_random"], strict=True):
            if physics is not None:
                _set_physics(env, physics)
                env.unwrapped.np_random = generator
    except Exception:  # e.g. a wrapper class renamed since: the run resumes from a reset, and says so
        return False
    base.envs = envs
    for name, value in state["vec_env"].items():
        setattr(base, name, value)
    for layer, values in zip(layers, state["layers"], strict=True):
        for name, value in values.items():
            setattr(layer, name, value)
    return True


def rng_state(action_space) -> dict:
    """The global RNGs' states and that of `action_space`'s generator."""
    return {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state(),
            "action_space": action_space.np_random.bit_generator.state}


def set_rng_state(state: dict, action_space) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
    action_space.np_random.bit_generator.state = state["action_space"]
