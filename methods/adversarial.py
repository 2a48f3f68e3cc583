"""GAIL and AIRL from the imitation library (its PPO generator, its reward nets), on our gymnasium 1.4 envs.

- `gail`: Ho & Ermon (2016); imitation's `GAIL` with a `BasicRewardNet` (running-normalised inputs).
- `airl`: Fu et al. (2017); imitation's `AIRL` with a `BasicShapedRewardNet` g(s, a) + γh(s') − h(s).
  Both evaluate the generator policy, trained while the discriminator learns (env interaction counted).
- `airl-transfer`: AIRL, then a fresh agent (the env's PPO/TD3, Tables 2–3) trained on AIRL's learned reward
  g alone (imitation's `reward_test`): the reward-transfer use the AIRL paper argues for.

Under `paper` episodes end early, so imitation runs with `allow_variable_horizon=True`: a discriminator reward
positive on average then pays the generator to survive (Kostrikov et al. 2019; compare the `constant` control).
Under `fixed` every episode lasts the horizon and imitation's check stays on. There Hopper and Walker2d absorb
after a fall; `generator_absorbing = "bootstrapped"` gives the generator DAC's treatment instead: termination on,
and at each fall the absorbing state's value under the discriminator's reward, γ·r(s_T, a, s_T)/(1 − γ) (as RL on
a learned reward is paid: `bench.stages.reward_env`), while the discriminator still sees each fallen episode padded
to the horizon with (s_T, a ~ π(·|s_T), s_T), the absorbing env's data.

Defaults are imitation's documented CartPole example (PPO batch 64, lr 4e-4, γ 0.95, 5 epochs, 8 envs, demo batch
1024, 8 discriminator updates a round). `generator` names an RL setup (`bench.core.envs.RL_SETUPS`) instead: the
RL the harness runs on a learned reward, so that both kinds of method spend the same RL on a continuous env. Its
VecNormalize sits above imitation's reward wrapper: discriminator, buffer and demonstrations stay in raw
observations; AIRL's log π(a|s) term normalises its buffer's observations with the generator's statistics.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from bench.core import snapshot
from bench.core.agents import build_agent, make_env
from bench.core.config import not_in_run_key, option_added_later
from bench.core.envs import AlgoSpec, rl_setup
from bench.core.errors import BenchError
from bench.core.policies import SB3Policy
from bench.core.rollout import TransitionVecEnv, terminated, true_next_obs
from bench.core.store import atomic_write
from methods import register
from methods.base import Learned, ReportInfo, RunLog, SavedReward, Task


@dataclass(frozen=True)
class AdversarialConfig:
    total_timesteps: int = 800_000
    """Generator env steps (imitation's CartPole example)."""
    n_envs: int = 8
    n_steps: int = 2048
    """PPO rollout length per env; one GAIL/AIRL round = n_envs × n_steps env steps."""
    batch_size: int = 64
    learning_rate: float = 4e-4
    gamma: float = 0.95
    n_epochs: int = 5
    ent_coef: float = 0.0
    demo_batch_size: int = 1024
    gen_replay_buffer_capacity: int = 512
    n_disc_updates_per_round: int = 8
    allow_variable_horizon: bool = True
    checkpoint_rounds: int = not_in_run_key(10)
    """Save a resumable checkpoint every this many rounds (0: never); a short run never reaches one."""
    generator_absorbing: Literal["stepped", "bootstrapped"] = option_added_later("stepped")
    """Under `fixed`, on an env that absorbs after a fall: the generator steps through the absorbing tail in the env
    ("stepped"), or trains with termination on and the absorbing state bootstrapped, its discriminator data padded
    to the horizon ("bootstrapped", DAC's; see the module docstring)."""
    generator: str | None = option_added_later(None)
    """An RL setup (`bench.core.envs.RL_SETUPS`, PPO) whose settings, env count and normalisation the generator
    takes in place of the PPO fields above (n_envs … ent_coef, which must then stay at their defaults)."""

    def __post_init__(self) -> None:
        if self.generator is not None:
            setup = rl_setup(self.generator)
            if setup.algo != "PPO":
                raise ValueError(f"generator '{self.generator}' is {setup.algo}; the generator here is PPO")
            defaults = AdversarialConfig()
            clash = [f for f in _GENERATOR_FIELDS if getattr(self, f) != getattr(defaults, f)]
            if clash:
                raise ValueError(f"generator '{self.generator}' sets the generator's PPO; drop {', '.join(clash)}")
        if self.total_timesteps < (round_steps := self.round_steps()):
            raise ValueError(f"total_timesteps {self.total_timesteps} is less than one round of the generator "
                             f"({round_steps} env steps: envs × rollout length), so nothing would train")

    def round_steps(self) -> int:
        """Env steps of one GAIL/AIRL round: one PPO rollout of every env."""
        setup = self.generator_setup()
        return setup.n_envs * int(setup.hyperparams["n_steps"])

    def generator_setup(self) -> AlgoSpec:
        """The generator's PPO: the named setup, or this config's own fields (no normalisation)."""
        if self.generator is not None:
            return rl_setup(self.generator)
        return AlgoSpec("PPO", self.total_timesteps, n_envs=self.n_envs, source="imitation's CartPole example",
                        hyperparams={"n_steps": self.n_steps, "batch_size": self.batch_size,
                                     "learning_rate": self.learning_rate, "gamma": self.gamma,
                                     "n_epochs": self.n_epochs, "ent_coef": self.ent_coef})


_GENERATOR_FIELDS = ("n_envs", "n_steps", "batch_size", "learning_rate", "gamma", "n_epochs", "ent_coef")


class ImitationReward(SavedReward):
    """An imitation reward net behind our batched RewardModel protocol."""

    def __init__(self, net) -> None:
        self.net = net
        self.device = next(net.parameters()).device

    def reward(self, obs: np.ndarray, acts: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        dones = np.zeros(len(obs), dtype=bool)
        return self.net.predict_processed(np.asarray(obs), np.asarray(acts), np.asarray(next_obs), dones)


def train_adversarial(algorithm: str, task: Task, cfg: AdversarialConfig, seed: int, log: RunLog):
    """Run imitation's GAIL or AIRL; returns the trainer (generator in `gen_algo`, reward in `reward_test`)."""
    from imitation.algorithms.adversarial.airl import AIRL
    from imitation.algorithms.adversarial.gail import GAIL
    from imitation.rewards.reward_nets import BasicRewardNet, BasicShapedRewardNet
    from imitation.util import logger as imit_logger
    from imitation.util.networks import RunningNorm

    torch.manual_seed(seed)
    setup = cfg.generator_setup()
    spec, bootstrapped = task.spec, cfg.generator_absorbing == "bootstrapped"
    if bootstrapped:
        if not spec.is_fixed_horizon or spec.absorbing_in_rl is None:
            raise BenchError(f"generator_absorbing = 'bootstrapped' needs an env that absorbs after its end under "
                             f"`fixed`; {spec.env_id} under `{spec.protocol}` has no absorbing state")
        spec = spec.with_absorbing_in_rl("bootstrapped")
    venv = make_env(spec, setup.n_envs, seed, for_rl=bootstrapped)
    learner = build_agent(setup, venv, cfg.total_timesteps, seed, device="cpu")
    net_cls = BasicRewardNet if algorithm == "gail" else BasicShapedRewardNet
    reward_net = net_cls(venv.observation_space, venv.action_space, normalize_input_layer=RunningNorm)
    workdir = task.workdir / algorithm if task.workdir else None
    trainer_cls = GAIL if algorithm == "gail" else AIRL
    gamma = setup.hyperparams.get("gamma", 0.99)
    if bootstrapped:
        trainer_cls = _absorbing_bootstrapped(trainer_cls, gamma, horizon=task.spec.horizon)
    if setup.normalize:
        # a bootstrapped value is ~1/(1 − γ) steps' reward in one: unclipped, as in the RL stage
        trainer_cls = _behind_vecnormalize(trainer_cls, gamma=gamma, clip_reward=np.inf if bootstrapped else 10.0)
    trainer = trainer_cls(
        demonstrations=task.demos.to_trajectories(),
        demo_batch_size=min(cfg.demo_batch_size, len(task.demos)),
        gen_replay_buffer_capacity=cfg.gen_replay_buffer_capacity,
        n_disc_updates_per_round=cfg.n_disc_updates_per_round,
        venv=venv,
        gen_algo=learner,
        reward_net=reward_net,
        allow_variable_horizon=cfg.allow_variable_horizon and not task.spec.is_fixed_horizon,
        log_dir=str(workdir or "."),
        custom_logger=imit_logger.configure(str(workdir) if workdir else None, ["csv"]),
    )

    trainer._endless_expert_iterator = DemoBatches(trainer._demo_data_loader)  # the same batches, and their place
    rounds = cfg.total_timesteps // trainer.gen_train_timesteps  # as imitation counts them; ≥ 1 (the config)
    ckpt = RoundCheckpoint(workdir / CHECKPOINT if workdir and cfg.checkpoint_rounds else None,
                           rounds * trainer.gen_train_timesteps)
    done = ckpt.restore(trainer, log)

    def on_round(round_num: int) -> None:  # after the round's generator and discriminator updates
        returns = [ep["r"] for ep in learner.ep_info_buffer]  # SB3's Monitor: the env's true reward
        if returns:
            log.log(int(learner.num_timesteps), generator_true_return=float(np.mean(returns)))
        if ckpt.path and (finished := done + round_num + 1) % cfg.checkpoint_rounds == 0 and finished < rounds:
            ckpt.save(trainer, log, finished)

    if rounds > done:
        trainer.train((rounds - done) * trainer.gen_train_timesteps, callback=on_round)
    log.env_steps = int(learner.num_timesteps)
    if (norm := learner.get_vec_normalize_env()) is not None:
        norm.training = False  # the statistics stay as training left them
    return trainer


class DemoBatches:
    """imitation's endless iterator over the demonstrations' DataLoader (`util.endless_iter`: a shuffled epoch after
    another, each drawn when its first batch is asked for), which also knows its place: the global torch RNG state
    its epoch was drawn from and the batches taken since. `restore` draws that epoch again and skips them, so a
    resumed run gets the uninterrupted run's next batch. It draws exactly what imitation's iterator draws."""

    def __init__(self, loader) -> None:
        self.loader, self.epoch, self.epoch_rng, self.taken = loader, None, None, 0

    def __iter__(self) -> DemoBatches:
        return self

    def __next__(self):
        while True:
            if self.epoch is None:
                self.epoch_rng, self.taken = torch.get_rng_state(), 0
                self.epoch = iter(self.loader)
            try:
                batch = next(self.epoch)
            except StopIteration:
                self.epoch = None
                continue
            self.taken += 1
            return batch

    def state(self) -> dict[str, torch.Tensor]:
        return {} if self.epoch is None else {"epoch_rng": self.epoch_rng, "taken": torch.tensor(self.taken)}

    def restore(self, state: dict[str, torch.Tensor]) -> None:
        if not state:
            self.epoch = None
            return
        now = torch.get_rng_state()
        torch.set_rng_state(state["epoch_rng"])
        self.epoch, self.epoch_rng, self.taken = iter(self.loader), state["epoch_rng"], int(state["taken"])
        for _ in range(self.taken):
            next(self.epoch)
        torch.set_rng_state(now)


CHECKPOINT = "checkpoint.pt"
"""In the method's workdir (`work/gail/`, `work/airl/`), beside imitation's own logs."""


class RoundCheckpoint:
    """Resumable GAIL/AIRL: after every few rounds, the generator (policy and optimiser), its VecNormalize
    statistics, the discriminator (reward net, its RunningNorm, optimiser), the generator replay buffer, the global
    RNGs (imitation samples its batches from numpy's and torch's), the curves, and what is in flight at a round's
    end (`_in_flight`: the envs mid-episode with imitation's buffer of their episodes, SB3's last observations, the
    demonstrations' place in their epoch), in one file. A killed run continues from the last round saved as the
    uninterrupted run does, bit for bit; where the envs cannot be captured (Box2D) or the checkpoint predates
    `_in_flight`, the envs restart from a reset. `generator_resumes` in the record lists (round, exact) of each
    resume. Saving draws no random numbers. Short runs (smoke) are never checkpointed: rerun, they give the same
    result."""

    def __init__(self, path: Path | None, total_timesteps: int) -> None:
        self.path, self.total = path, total_timesteps
        self.resumes: list[tuple[int, bool]] = []
        """(round, exact) of every resume so far: exact where the envs were put back mid-episode (not Box2D, not a
        checkpoint made before it could); the record's metric `generator_resumes`."""

    @staticmethod
    def progress(path: Path) -> tuple[str, int, int, float]:
        """("round N, " and `snapshot.resume_label`, env steps done, env steps in all, wall s) of a file
        (`bench status`)."""
        state = torch.load(path, weights_only=True)
        return (f"round {state['rounds']}, {snapshot.resume_label('envs' in state)}", int(state["num_timesteps"]), int(state["total_timesteps"]),
                float(state["wall_s"]))

    def save(self, trainer, log: RunLog, rounds: int) -> None:
        assert self.path is not None
        buffer = trainer._gen_replay_buffer._buffer
        norm = trainer.gen_algo.get_vec_normalize_env()
        with tempfile.TemporaryDirectory() as tmp:  # SB3 saves to a file; its bytes go into the one checkpoint
            trainer.gen_algo.save(Path(tmp) / "generator.zip")
            generator = (Path(tmp) / "generator.zip").read_bytes()
        state = {
            "rounds": rounds, "num_timesteps": int(trainer.gen_algo.num_timesteps), "total_timesteps": self.total, "wall_s": time.monotonic() - log.started,
            "generator": torch.frombuffer(bytearray(generator), dtype=torch.uint8),
            "normalize": _rms_state(norm) if norm is not None else {},
            "reward_net": trainer._reward_net.state_dict(), "disc_opt": trainer._disc_opt.state_dict(),
            "steps": torch.tensor([trainer._global_step, trainer._disc_step]),
            # the transitions; their `infos` (Monitor dicts) are read by no discriminator and not kept
            "buffer": {k: torch.as_tensor(v) for k, v in buffer._arrays.items() if v.dtype != object},
            "buffer_fill": torch.tensor([buffer._idx, buffer._n_data]),
            "rng": {"torch": torch.get_rng_state(), "numpy": _numpy_rng_state()},
            "curves": {k: torch.tensor(v, dtype=torch.float64) for k, v in log.curves.items()},
            **_in_flight(trainer),
            "resumes": torch.tensor(self.resumes, dtype=torch.int64).reshape(-1, 2),
        }
        atomic_write(self.path, lambda tmp: torch.save(state, tmp))

    def restore(self, trainer, log: RunLog) -> int:
        """Rounds already done (0: no checkpoint), with every saved state put back into `trainer` and `log`."""
        if self.path is None or not self.path.exists():
            return 0
        state = torch.load(self.path, weights_only=True)
        with tempfile.TemporaryDirectory() as tmp:
            (Path(tmp) / "generator.zip").write_bytes(state["generator"].numpy().tobytes())
            trainer.gen_algo.set_parameters(str(Path(tmp) / "generator.zip"), exact_match=True, device="cpu")
        trainer.gen_algo.num_timesteps = int(state["num_timesteps"])
        if (norm := trainer.gen_algo.get_vec_normalize_env()) is not None:
            _load_rms_state(norm, state["normalize"])
        trainer._reward_net.load_state_dict(state["reward_net"])
        trainer._disc_opt.load_state_dict(state["disc_opt"])
        trainer._global_step, trainer._disc_step = (int(x) for x in state["steps"])
        buffer = trainer._gen_replay_buffer._buffer
        for k, v in state["buffer"].items():
            buffer._arrays[k][...] = v.numpy()
        for k in buffer._arrays.keys() - state["buffer"].keys():
            buffer._arrays[k][...] = [{} for _ in range(len(buffer._arrays[k]))]
        buffer._idx, buffer._n_data = (int(x) for x in state["buffer_fill"])
        torch.set_rng_state(state["rng"]["torch"])
        keys, (pos, has_gauss, cached) = state["rng"]["numpy"][0], state["rng"]["numpy"][1].tolist()
        np.random.set_state(("MT19937", keys.numpy().astype(np.uint32), int(pos), int(has_gauss), cached))
        log.curves.clear()
        log.curves.update({k: [(int(step), float(v)) for step, v in points.tolist()]
                           for k, points in state["curves"].items()})
        log.started = time.monotonic() - float(state["wall_s"])  # the cost counts every attempt
        earlier = [(int(r), bool(e)) for r, e in state["resumes"].tolist()] if "resumes" in state else []
        self.resumes = [*earlier, (int(state["rounds"]), _restore_in_flight(trainer, state))]
        log.metrics["generator_resumes"] = [list(r) for r in self.resumes]
        return int(state["rounds"])


def _in_flight(trainer) -> dict:
    """What is mid-way at a round's end, where it can be captured: the generator's envs mid-episode with imitation's
    buffer of their episodes (`bench.core.snapshot`), the generator's last observations and episode infos (SB3
    steps on from them instead of resetting), and the demonstrations' place in their epoch (`DemoBatches`)."""
    gen = trainer.gen_algo
    envs = snapshot.capture(gen.get_env())
    if envs is None:
        return {}
    episodes = [[ep["r"], ep["l"], ep["t"]] for ep in gen.ep_info_buffer]
    return {"envs": torch.frombuffer(bytearray(envs), dtype=torch.uint8),
            "last_obs": torch.as_tensor(gen._last_obs), "episode_starts": torch.as_tensor(gen._last_episode_starts),
            "episode_infos": torch.tensor(episodes, dtype=torch.float64).reshape(-1, 3),
            "demo_batches": trainer._endless_expert_iterator.state()}


def _restore_in_flight(trainer, state: dict) -> bool:
    gen = trainer.gen_algo
    if "envs" not in state or not snapshot.restore(gen.get_env(), state["envs"].numpy().tobytes()):
        return False
    gen._last_obs, gen._last_episode_starts = state["last_obs"].numpy(), state["episode_starts"].numpy()
    # SB3's learn keeps a buffer it finds (not resetting the step count), as it does from one round to the next
    gen.ep_info_buffer = deque(({"r": r, "l": int(n), "t": t} for r, n, t in state["episode_infos"].tolist()),
                               maxlen=gen._stats_window_size)
    gen.ep_success_buffer = deque(maxlen=gen._stats_window_size)  # no env here reports success
    trainer._endless_expert_iterator.restore(state["demo_batches"])
    return True


def _numpy_rng_state() -> tuple[torch.Tensor, torch.Tensor]:
    _, keys, pos, has_gauss, cached = np.random.get_state()
    return torch.from_numpy(keys.astype(np.int64)), torch.tensor([pos, has_gauss, cached], dtype=torch.float64)


def _rms_state(norm) -> dict[str, torch.Tensor]:
    return {f"{name}.{part}": torch.as_tensor(np.asarray(getattr(getattr(norm, name), part), dtype=np.float64))
            for name in ("obs_rms", "ret_rms") for part in ("mean", "var", "count")}


def _load_rms_state(norm, state: dict[str, torch.Tensor]) -> None:
    for key, value in state.items():
        name, part = key.split(".")
        rms = getattr(norm, name)
        setattr(rms, part, value.numpy().copy() if value.ndim else float(value))


def generator_policy(trainer) -> SB3Policy:
    """The generator's deterministic policy on raw observations (through its VecNormalize statistics, if any)."""
    norm = trainer.gen_algo.get_vec_normalize_env()
    return SB3Policy(trainer.gen_algo, norm.normalize_obs if norm is not None else None)


def _behind_vecnormalize(trainer_cls: type, gamma: float, clip_reward: float = 10.0) -> type:
    """`trainer_cls` whose generator trains behind VecNormalize, above imitation's reward wrapper (observations
    and the discriminator reward normalised for the generator only), and whose log π(a|s) (AIRL's discriminator)
    sees the buffer's raw observations as the generator would."""
    from stable_baselines3.common.vec_env import VecNormalize

    class Normalized(trainer_cls):
        def __init__(self, **kwargs) -> None:
            super().__init__(**kwargs)
            self.venv_train = VecNormalize(self.venv_wrapped, gamma=gamma, clip_reward=clip_reward)
            self.gen_algo.set_env(self.venv_train)

        def _get_log_policy_act_prob(self, obs_th: torch.Tensor, acts_th: torch.Tensor):
            obs = self.venv_train.normalize_obs(obs_th.cpu().numpy())
            return super()._get_log_policy_act_prob(torch.as_tensor(obs, device=obs_th.device), acts_th)

    Normalized.__name__ = f"{trainer_cls.__name__}BehindVecNormalize"
    return Normalized


def _absorbing_bootstrapped(trainer_cls: type, gamma: float, horizon: int) -> type:
    """`trainer_cls` whose generator trains with termination on and the absorbing state bootstrapped at each fall
    (`DiscriminatorRewardVecEnv`), and whose discriminator data are padded to the horizon (`pad_to_horizon`) and
    drawn a round at a time (`round_sample`), so that both are the absorbing env's. imitation's fixed-horizon
    check stays on and checks the padding."""

    class Bootstrapped(trainer_cls):
        def __init__(self, **kwargs) -> None:
            super().__init__(**kwargs)
            self.venv_wrapped = DiscriminatorRewardVecEnv(self.venv_buffering, self.reward_train.predict_processed,
                                                          gamma, self.absorbing_actions)
            self.gen_callback = None  # imitation's callback logs its own reward wrapper, replaced here
            self.venv_train = self.venv_wrapped
            self.gen_algo.set_env(self.venv_train)

        def absorbing_actions(self, obs: np.ndarray) -> np.ndarray:
            """The generator's own actions at absorbing states, sampled (raw observations)."""
            norm = self.gen_algo.get_vec_normalize_env()
            return self.gen_algo.predict(norm.normalize_obs(obs) if norm is not None else obs, deterministic=False)[0]

        def train_gen(self, total_timesteps: int | None = None, learn_kwargs=None) -> None:
            """imitation's `train_gen`, with each fallen episode padded to the horizon before the buffer."""
            from imitation.data import rollout

            with self.logger.accumulate_means("gen"):
                self.gen_algo.learn(total_timesteps=total_timesteps or self.gen_train_timesteps,
                                    reset_num_timesteps=False, callback=self.gen_callback, **(learn_kwargs or {}))
                self._global_step += 1
            trajs, ep_lens = self.venv_buffering.pop_trajectories()
            padded, ep_lens = pad_to_horizon(trajs, ep_lens, horizon, self.absorbing_actions)
            self._check_fixed_horizon(ep_lens)
            flat = rollout.flatten_trajectories_with_rew(padded)
            self._gen_replay_buffer.store(round_sample(flat, self.gen_train_timesteps))

    Bootstrapped.__name__ = f"{trainer_cls.__name__}AbsorbingBootstrapped"
    return Bootstrapped


def round_sample(transitions, n: int):
    """`n` of a round's padded transitions, drawn uniformly without replacement (numpy's global RNG, which the
    round checkpoint keeps), in their order. The absorbing env's round is `n` env steps, absorbing ones included;
    padded, a round of `n` live steps holds more transitions of the same distribution, and imitation's buffer would
    keep only the last ones (the last few episodes): a uniform draw of `n` is the absorbing env's round in
    distribution."""
    if len(transitions) <= n:
        return transitions
    keep = np.sort(np.random.choice(len(transitions), size=n, replace=False))
    # imitation's Transitions index by int or slice only: the fields are taken one by one
    return dataclasses.replace(transitions, **{f.name: getattr(transitions, f.name)[keep]
                                               for f in dataclasses.fields(transitions)})


def pad_to_horizon(trajs, ep_lens, horizon: int, actions):
    """BufferingWrapper's trajectories (the finished ones first, `ep_lens` theirs, then the fragments a round's
    end cut) with each episode that ended before `horizon` (a fall) continued to it in the absorbing state, as the
    absorbing env continues it: observation s_T frozen, actions the policy's own sampled at s_T, reward 0 (the
    discriminator reads none). Returns the trajectories and the finished episodes' lengths, now all `horizon`."""
    from imitation.data.types import TrajectoryWithRew

    out, lengths = [], []
    for i, traj in enumerate(trajs):
        n = horizon - ep_lens[i] if i < len(ep_lens) else 0
        if n > 0:
            final = np.repeat(traj.obs[-1:], n, axis=0)
            acts = np.asarray(actions(final)).reshape((n, *traj.acts.shape[1:])).astype(traj.acts.dtype)
            traj = TrajectoryWithRew(obs=np.concatenate([traj.obs, final]), acts=np.concatenate([traj.acts, acts]),
                                     infos=None, terminal=True, rews=np.concatenate([traj.rews, np.zeros(n)]))
        out.append(traj)
        if i < len(ep_lens):
            lengths.append(ep_lens[i] + max(n, 0))
    return out, lengths


class DiscriminatorRewardVecEnv(TransitionVecEnv):
    """The generator's reward, `reward_fn(s, a, s′, done)` (imitation's `predict_processed`), with the absorbing
    state's value γ·r(s_T, a, s_T)/(1 − γ) added at each fall, a the policy's own at s_T. `done` is the time limit
    alone: a fall continues in the absorbing env, so AIRL's shaping γh(s′) is paid there as it would be."""

    def __init__(self, venv, reward_fn, gamma: float, absorbing_actions) -> None:
        super().__init__(venv)
        self.reward_fn, self.gamma, self.absorbing_actions = reward_fn, gamma, absorbing_actions

    def step_wait(self):
        obs, _, dones, infos = self.venv.step_wait()
        next_obs, fell = true_next_obs(obs, dones, infos), terminated(dones, infos)
        live = np.asarray(self.reward_fn(self.last_obs, self.last_actions, next_obs, dones & ~fell))
        rewards = live.astype(np.float64)
        if fell.any():
            final = next_obs[fell]
            absorbed = self.reward_fn(final, self.absorbing_actions(final), final, np.zeros(len(final), dtype=bool))
            rewards[fell] += self.gamma * np.asarray(absorbed, dtype=np.float64) / (1.0 - self.gamma)
        self.last_obs = obs
        return obs, rewards.astype(np.float32), dones, infos


class _Adversarial:
    needs = frozenset({"expert_actions", "env"})
    returns = "policy"
    config_cls = AdversarialConfig
    algorithm = "gail"

    def fit(self, task: Task, cfg: AdversarialConfig, seed: int, log: RunLog) -> Learned:
        trainer = train_adversarial(self.algorithm, task, cfg, seed, log)
        return Learned(policy=generator_policy(trainer))


@register
class GAILMethod(_Adversarial):
    name = "gail"
    algorithm = "gail"
    description = "GAIL (imitation library): adversarial imitation, generator policy evaluated"
    report = ReportInfo("policy", order=60)


@register
class AIRLMethod(_Adversarial):
    name = "airl"
    algorithm = "airl"
    description = "AIRL (imitation library): adversarial IRL, generator policy evaluated"
    report = ReportInfo("policy", order=61)


@register
class AIRLTransfer(_Adversarial):
    name = "airl-transfer"
    algorithm = "airl"
    returns = "reward"
    description = "AIRL's learned reward g(s, a), re-optimised by a fresh PPO/TD3 agent (reward transfer)"
    report = ReportInfo("reward", order=62)

    def fit(self, task: Task, cfg: AdversarialConfig, seed: int, log: RunLog) -> Learned:
        trainer = train_adversarial(self.algorithm, task, cfg, seed, log)
        return Learned(reward=ImitationReward(trainer.reward_test))
