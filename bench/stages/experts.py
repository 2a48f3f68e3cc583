"""Experts: train (resumably), load and score SB3 agents on the env's true reward.

Layout: results/experts/ENV/<algo>-<steps>-seed<S>/ holds model.zip (the finished expert), scorecard.json, and,
while training, checkpoint/ (model, replay buffer, progress) which is deleted once the expert is finished.
A killed `bench experts train` rerun with the same arguments continues from the last checkpoint.
"""

from __future__ import annotations

import logging
import shutil
from dataclasses import dataclass
from operator import attrgetter
from pathlib import Path

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm

from bench.core.agents import load_agent, make_env
from bench.core.config import Budget
from bench.core.envs import AlgoSpec, EnvSpec
from bench.core.errors import BenchError
from bench.core.policies import SB3Policy
from bench.core.seeding import SELECTION_SEED_BASE, seed_everything
from bench.core.store import atomic_write, config_hash, locked, read_json, versions, write_json
from bench.stages.evaluate import evaluate
from bench.stages.resumable import checkpoint_every, learn_resumably, resume_or_build

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExpertKey:
    """Which expert: env, algorithm settings, steps and seed (a smoke expert never replaces a real one)."""

    spec: EnvSpec
    timesteps: int
    seed: int
    algo: AlgoSpec

    @property
    def name(self) -> str:
        base = f"{self.algo.algo.lower()}-{self.timesteps}-seed{self.seed}"
        if self.algo.hyperparams != self.spec.expert.hyperparams:  # a budget changed them: a different expert
            base += "-" + config_hash(dict(self.algo.hyperparams))[:6]
        return base

    def dir(self, results: Path) -> Path:
        return results / "experts" / self.spec.env_id / self.name


def expert_key(spec: EnvSpec, budget: Budget, seed: int | None = None) -> ExpertKey:
    """Experts train and are scored under the `paper` protocol whatever the run's protocol: the same expert
    gives the demonstrations of every protocol."""
    spec = spec.under("paper")
    steps = budget.expert_timesteps or spec.expert.timesteps
    algo = spec.expert.with_overrides(budget.expert_hyperparams)
    return ExpertKey(spec, steps, budget.expert_seed if seed is None else seed, algo)


def _device(algo: AlgoSpec) -> str:
    # SB3's MLP policies run faster on CPU for PPO; off-policy algorithms profit from a GPU's big batches.
    return "cpu" if algo.algo == "PPO" else "auto"


def train_expert(key: ExpertKey, results: Path, eval_episodes: int, progress: bool = False) -> dict:
    """Train the expert (or continue a killed run), save it, score it; returns the score card.

    Holds the expert directory's lock throughout: a second trainer (another grid, `bench experts train`) waits,
    then finds the finished expert."""
    with locked(key.dir(results) / ".lock"):
        return _train(key, results, eval_episodes, progress)


def _train(key: ExpertKey, results: Path, eval_episodes: int, progress: bool) -> dict:
    out = key.dir(results)
    if (out / "scorecard.json").exists() and (out / "model.zip").exists():
        log.info("expert %s/%s already trained", key.spec.env_id, key.name)
        return read_json(out / "scorecard.json")
    seed_everything(key.seed)
    env = make_env(key.spec, key.algo.n_envs, key.seed)
    ckpt = out / "checkpoint"
    resumed = resume_or_build(ckpt, key.algo, env, key.timesteps, key.seed, _device(key.algo))
    if resumed.done:
        log.info("resuming expert %s/%s at %d of %d steps", key.spec.env_id, key.name, resumed.done, key.timesteps)
    wall = learn_resumably(resumed, key.timesteps, ckpt, checkpoint_every(key.timesteps), progress_bar=progress)
    model = resumed.model
    _drop_optimizer_state(model)
    atomic_write(out / "model.zip", lambda p: model.save(p))
    env.close()
    card = score_card(key, results, eval_episodes, train_wall_s=wall, resumed_at=resumed.done,
                      refilled_at=resumed.refilled_at)
    shutil.rmtree(ckpt, ignore_errors=True)
    return card


def _drop_optimizer_state(model: BaseAlgorithm) -> None:
    """Empty the Adam moments before the final save: a finished expert only acts (demos, evaluation), never
    trains on, so they would only double model.zip (TD3: 6.4 -> 3.2 MB). The policy weights are untouched."""
    names, _ = model._get_torch_save_params()
    for name in names:
        if name.endswith("optimizer"):
            attrgetter(name)(model).state.clear()


def load_expert(key: ExpertKey, results: Path) -> SB3Policy:
    path = key.dir(results) / "model.zip"
    if not path.exists():
        raise BenchError(
            f"no expert at {path}: train it with `bench experts train {key.spec.env_id} --seed {key.seed}`"
        )
    return SB3Policy(load_agent(key.algo.algo, path, device=_device(key.algo)))


def score_card(
    key: ExpertKey, results: Path, eval_episodes: int, train_wall_s: float | None = None, resumed_at: int = 0,
    refilled_at: list[int] | None = None,
) -> dict:
    """Evaluate the saved expert on the true reward and write scorecard.json beside it."""
    out = key.dir(results)
    previous = read_json(out / "scorecard.json") if (out / "scorecard.json").exists() else {}
    result = evaluate(load_expert(key, results), key.spec, eval_episodes, seed=key.seed)
    card = {
        "env": key.spec.env_id,
        "algo": key.algo.algo,
        "algo_source": key.algo.source,
        "hyperparams": dict(key.algo.hyperparams),
        "n_envs": key.algo.n_envs,
        "timesteps": key.timesteps,
        "seed": key.seed,
        "train_wall_s": train_wall_s if train_wall_s is not None else previous.get("train_wall_s"),
        "resumed_at_step": resumed_at or previous.get("resumed_at_step", 0),
        # Resumes that found no replay buffer (checkout without it) and refilled it from the policy first.
        "replay_buffer_refilled_at": refilled_at if refilled_at is not None else previous.get(
            "replay_buffer_refilled_at", []),
        "eval": result.to_dict(),
        "versions": versions(),
    }
    write_json(out / "scorecard.json", card)
    return card


def selection_card(key: ExpertKey, results: Path, n_episodes: int) -> dict:
    """Score a candidate expert on the selection episodes (seeds of `SELECTION_SEED_BASE`, which no
    demonstration, diagnostic or grid evaluation uses) and keep the result in its score card under "selection",
    with every episode the env ended early: its seed, length, return and initial state, so that the starts an
    expert still fails from can be looked at. Choosing an expert by this true return is legitimate (it is the
    data source, not a method under test); the report says it was done."""
    out = key.dir(results)
    card = read_json(out / "scorecard.json")
    result = evaluate(load_expert(key, results), key.spec, n_episodes, seed=0, seed_base=SELECTION_SEED_BASE)
    falls = []
    env = key.spec.make()
    try:
        for i in np.flatnonzero(result.terminated):
            first_obs, _ = env.reset(seed=result.seeds[i])
            falls.append({"seed": result.seeds[i], "length": int(result.lengths[i]),
                          "return": float(result.returns[i]), "initial_obs": first_obs.tolist()})
    finally:
        env.close()
    card["selection"] = {**result.to_dict(), "seed_base": SELECTION_SEED_BASE, "falls": falls}
    write_json(out / "scorecard.json", card)
    return card


def ensure_expert(key: ExpertKey, results: Path, eval_episodes: int) -> SB3Policy:
    """The expert, trained first if it does not exist yet (shared by every method and seed of a grid)."""
    if not (key.dir(results) / "model.zip").exists():
        train_expert(key, results, eval_episodes)
    return load_expert(key, results)


def all_score_cards(results: Path) -> list[dict]:
    """Every expert's score card, with its `name`: its directory's, the expert's key name (`ExpertKey.name`)."""
    root = results / "experts"
    cards = []
    for path in sorted(root.glob("*/*/scorecard.json")):
        try:
            cards.append({**read_json(path), "name": path.parent.name})
        except (OSError, ValueError) as e:
            raise BenchError(f"unreadable score card {path}: {e}") from e
    return cards
