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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from bench.core.agents import make_env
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
    from stable_baselines3 import PPO

    torch.manual_seed(seed)
    venv = make_env(task.spec, cfg.n_envs, seed)
    learner = PPO(
        "MlpPolicy", venv, n_steps=cfg.n_steps, batch_size=cfg.batch_size, learning_rate=cfg.learning_rate,
        gamma=cfg.gamma, n_epochs=cfg.n_epochs, ent_coef=cfg.ent_coef, seed=seed, device="cpu", verbose=0,
    )
    net_cls = BasicRewardNet if algorithm == "gail" else BasicShapedRewardNet
    reward_net = net_cls(venv.observation_space, venv.action_space, normalize_input_layer=RunningNorm)
    workdir = task.workdir / algorithm if task.workdir else None
    trainer_cls = GAIL if algorithm == "gail" else AIRL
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
    return trainer


class _Adversarial:
    needs = frozenset({"expert_actions", "env"})
    returns = "policy"
    config_cls = AdversarialConfig
    algorithm = "gail"

    def fit(self, task: Task, cfg: AdversarialConfig, seed: int, log: RunLog) -> Learned:
        trainer = train_adversarial(self.algorithm, task, cfg, seed, log)
        return Learned(policy=SB3Policy(trainer.gen_algo))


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
