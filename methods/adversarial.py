"""GAIL and AIRL from the imitation library (its PPO generator, its reward nets), on our gymnasium 1.4 envs.

- `gail`: Ho & Ermon (2016); imitation's `GAIL` with a `BasicRewardNet` (running-normalised inputs).
- `airl`: Fu et al. (2017); imitation's `AIRL` with a `BasicShapedRewardNet` g(s, a) + γh(s') − h(s).
  Both evaluate the generator policy, trained while the discriminator learns (env interaction counted).
- `airl-transfer`: AIRL, then a fresh agent (the env's PPO/TD3, Tables 2–3) trained on AIRL's learned reward
  g alone (imitation's `reward_test`) — the reward-transfer use the AIRL paper argues for.

Variable horizons: CartPole, Hopper, Walker2d and BipedalWalker end episodes early. imitation refuses that unless
`allow_variable_horizon=True`, because episode length then leaks information: a discriminator reward that is
positive on average pays the generator to survive (Kostrikov et al. 2019) — compare with the `constant` control.
Under the `fixed` protocol every episode lasts the full horizon, so imitation runs with its check on
(`allow_variable_horizon=False`) whatever the config says: a variable-length episode there is a bug.
Defaults are imitation's documented CartPole example (PPO batch 64, lr 4e-4, γ 0.95, 5 epochs, 8 envs,
demo batch 1024, 8 discriminator updates a round); its tuned MuJoCo runs use 10⁷ steps.

`generator` names an RL setup (`bench.core.envs.RL_SETUPS`) for the generator instead: its PPO settings, env
count and normalisation, i.e. the RL that the harness runs on a learned reward, so that an adversarial method
and a reward method spend the same kind of RL on a continuous env (the budget gives both the same steps).
Normalisation is the RL stage's own VecNormalize, placed above imitation's reward wrapper: the discriminator,
its replay buffer and the demonstrations stay in raw observations, the generator sees normalised ones and a
discriminator reward scaled by its discounted return's spread. AIRL's discriminator scores log π(a|s) on raw
buffer observations, so they are normalised there with the generator's statistics (imitation's own tuned MuJoCo
configs normalise inside the policy instead, a RunningNorm feature extractor that AIRL's disc batches, expert
states included, then update).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from bench.core.agents import build_agent, make_env
from bench.core.config import option_added_later
from bench.core.envs import AlgoSpec, rl_setup
from bench.core.policies import SB3Policy
from methods import register
from methods.base import Learned, ReportInfo, RunLog, Task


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
    generator: str | None = option_added_later(None)
    """An RL setup (`bench.core.envs.RL_SETUPS`, PPO) whose settings, env count and normalisation the generator
    takes in place of the PPO fields above (n_envs … ent_coef, which must then stay at their defaults)."""

    def __post_init__(self) -> None:
        if self.generator is None:
            return
        setup = rl_setup(self.generator)
        if setup.algo != "PPO":
            raise ValueError(f"generator '{self.generator}' is {setup.algo}; the generator here is PPO")
        defaults = AdversarialConfig()
        clash = [f for f in _GENERATOR_FIELDS if getattr(self, f) != getattr(defaults, f)]
        if clash:
            raise ValueError(f"generator '{self.generator}' sets the generator's PPO; drop {', '.join(clash)}")

    def generator_setup(self) -> AlgoSpec:
        """The generator's PPO: the named setup, or this config's own fields (no normalisation)."""
        if self.generator is not None:
            return rl_setup(self.generator)
        return AlgoSpec("PPO", self.total_timesteps, n_envs=self.n_envs, source="imitation's CartPole example",
                        hyperparams={"n_steps": self.n_steps, "batch_size": self.batch_size,
                                     "learning_rate": self.learning_rate, "gamma": self.gamma,
                                     "n_epochs": self.n_epochs, "ent_coef": self.ent_coef})


_GENERATOR_FIELDS = ("n_envs", "n_steps", "batch_size", "learning_rate", "gamma", "n_epochs", "ent_coef")


class ImitationReward:
    """An imitation reward net behind our batched RewardModel protocol."""

    def __init__(self, net) -> None:
        self.net = net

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
    venv = make_env(task.spec, setup.n_envs, seed)
    learner = build_agent(setup, venv, cfg.total_timesteps, seed, device="cpu")
    net_cls = BasicRewardNet if algorithm == "gail" else BasicShapedRewardNet
    reward_net = net_cls(venv.observation_space, venv.action_space, normalize_input_layer=RunningNorm)
    workdir = task.workdir / algorithm if task.workdir else None
    trainer_cls = GAIL if algorithm == "gail" else AIRL
    if setup.normalize:
        trainer_cls = _behind_vecnormalize(trainer_cls, gamma=setup.hyperparams.get("gamma", 0.99))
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

    def on_round(round_num: int) -> None:
        returns = [ep["r"] for ep in learner.ep_info_buffer]  # SB3's Monitor: the env's true reward
        if returns:
            log.log(int(learner.num_timesteps), generator_true_return=float(np.mean(returns)))

    trainer.train(cfg.total_timesteps, callback=on_round)
    log.env_steps = int(learner.num_timesteps)
    if (norm := learner.get_vec_normalize_env()) is not None:
        norm.training = False  # the statistics stay as training left them
    return trainer


def generator_policy(trainer) -> SB3Policy:
    """The generator's deterministic policy on raw observations (through its VecNormalize statistics, if any)."""
    norm = trainer.gen_algo.get_vec_normalize_env()
    return SB3Policy(trainer.gen_algo, norm.normalize_obs if norm is not None else None)


def _behind_vecnormalize(trainer_cls: type, gamma: float) -> type:
    """`trainer_cls` whose generator trains behind VecNormalize, above imitation's reward wrapper (observations
    and the discriminator reward normalised for the generator only), and whose log π(a|s) (AIRL's discriminator)
    sees the buffer's raw observations as the generator would."""
    from stable_baselines3.common.vec_env import VecNormalize

    class Normalized(trainer_cls):
        def __init__(self, **kwargs) -> None:
            super().__init__(**kwargs)
            self.venv_train = VecNormalize(self.venv_wrapped, gamma=gamma)
            self.gen_algo.set_env(self.venv_train)

        def _get_log_policy_act_prob(self, obs_th: torch.Tensor, acts_th: torch.Tensor):
            obs = self.venv_train.normalize_obs(obs_th.cpu().numpy())
            return super()._get_log_policy_act_prob(torch.as_tensor(obs, device=obs_th.device), acts_th)

    Normalized.__name__ = f"{trainer_cls.__name__}BehindVecNormalize"
    return Normalized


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
