"""RL on a learned reward survives a kill: a rerun continues from the last checkpoint (PPO and TD3)."""

from __future__ import annotations

import tempfile

import numpy as np
import pytest
import torch
from stable_baselines3 import TD3
from stable_baselines3.common.vec_env import VecNormalize

from bench.core.agents import make_env
from bench.core.envs import AlgoSpec, get_spec
from bench.stages import resumable
from bench.stages.rl import train_on_reward


class _Survive:
    """+1 a step: enough to learn something on an env that ends early."""

    def reward(self, obs, acts, next_obs):
        return np.ones(len(obs))


class _KilledAt(Exception):
    pass


def _kill_after(step: int):
    def on_progress(done: int, total: int) -> None:
        if done >= step:
            raise _KilledAt
    return on_progress


@pytest.mark.parametrize("env_id, algo, steps", [
    ("CartPole-v1", AlgoSpec("PPO", 4096, hyperparams={"n_steps": 256, "batch_size": 64}), 4096),
    pytest.param("Pendulum-v1", AlgoSpec("TD3", 1200, hyperparams={"learning_starts": 200, "batch_size": 64,
                                                                   "action_noise_std": 0.1}), 1200,
                 marks=pytest.mark.slow),  # CartPole's run keeps the resume in the fast set
])
def test_killed_rl_resumes_from_its_checkpoint(tmp_path, monkeypatch, env_id, algo, steps):
    monkeypatch.setattr(resumable, "MIN_CHECKPOINT_STEPS", 0)  # checkpoint every 5% even of a short run
    temp = tmp_path / "tmp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    spec, ckpt = get_spec(env_id), tmp_path / "rl"
    with pytest.raises(_KilledAt):
        train_on_reward(spec, _Survive(), steps, seed=0, algo=algo, on_progress=_kill_after(steps // 2),
                        checkpoint=ckpt)
    saved = resumable.read_json(ckpt / "progress.json")
    assert 0 < saved["num_timesteps"] <= steps // 2
    if algo.algo == "TD3":
        assert (ckpt / "replay_buffer.pkl").exists()
    # The resume starts from the checkpoint's weights, not from a fresh network with the same seed.
    saved_weights = resumable.load_agent(algo.algo, ckpt / "model.zip", device="cpu").policy.state_dict()
    fresh_weights = resumable.build_agent(algo, make_env(spec, 1, 0), steps, 0, "cpu").policy.state_dict()
    restored = resumable.resume_or_build(ckpt, algo, make_env(spec, 1, 0), steps, 0, "cpu").model
    assert all(torch.equal(v, restored.policy.state_dict()[k]) for k, v in saved_weights.items())
    assert not all(torch.equal(v, fresh_weights[k]) for k, v in saved_weights.items())
    run = train_on_reward(spec, _Survive(), steps, seed=0, algo=algo, checkpoint=ckpt)
    assert run.resumed_at == saved["num_timesteps"], "it continued from the checkpoint, not from step 0"
    assert run.env_steps >= steps
    # The curve keeps the episodes finished before the kill, and goes on past it.
    assert [tuple(p) for p in saved["curve"]] == run.curve[: len(saved["curve"])]
    assert run.curve[-1][0] > saved["num_timesteps"]
    assert run.wall_s > saved["wall_s"]
    # The step tally too: every step of both attempts, each paid the learned +1 (Pendulum's own reward is < 0).
    assert saved["tally"]["steps"] == saved["num_timesteps"]
    assert run.tally.steps == run.env_steps and run.tally.absorbing_steps == 0
    assert run.tally.reward_sum_live == run.tally.steps
    assert not ckpt.exists(), "a finished run leaves no checkpoint (replay buffers are large)"
    assert not list(temp.glob("SB3-*")), "neither the fresh nor the resumed model left a log folder in the temp dir"


def test_short_rl_is_not_checkpointed(tmp_path):
    run = train_on_reward(get_spec("CartPole-v1"), _Survive(), 512, seed=0,
                          algo=AlgoSpec("PPO", 512, hyperparams={"n_steps": 128, "batch_size": 64}),
                          checkpoint=tmp_path / "rl")
    assert run.resumed_at == 0 and not (tmp_path / "rl").exists()


def test_resume_without_replay_buffer_refills_it_before_updating(tmp_path, monkeypatch):
    """A checkout that lacks the (never committed) replay buffer: TD3 first collects `learning_starts`
    transitions from the restored policy with no updates, then learns as before; the record says so."""
    monkeypatch.setattr(resumable, "MIN_CHECKPOINT_STEPS", 0)
    algo = AlgoSpec("TD3", 1200, hyperparams={"learning_starts": 200, "batch_size": 64, "action_noise_std": 0.1})
    spec, ckpt = get_spec("Pendulum-v1"), tmp_path / "rl"
    with pytest.raises(_KilledAt):
        train_on_reward(spec, _Survive(), 1200, seed=0, algo=algo, on_progress=_kill_after(600), checkpoint=ckpt)
    (ckpt / "replay_buffer.pkl").unlink()
    done = resumable.read_json(ckpt / "progress.json")["num_timesteps"]
    updates_before = TD3.load(ckpt / "model.zip", device="cpu")._n_updates

    resumed = resumable.resume_or_build(ckpt, algo, make_env(spec, 1, 0), 1200, 0, "cpu")
    assert resumed.refill == 200 and resumed.refilled_at == [done]
    assert resumed.model.replay_buffer.size() == 0
    resumable.learn_resumably(resumed, done + 200, ckpt, every=100)
    assert resumed.model.replay_buffer.size() == 200, "refilled from the restored policy"
    assert resumed.model._n_updates == updates_before, "no update while refilling"
    assert resumable.read_json(ckpt / "progress.json")[resumable.REFILLED_KEY] == [done]

    run = train_on_reward(spec, _Survive(), 1200, seed=0, algo=algo, checkpoint=ckpt)
    assert run.env_steps >= 1200 and run.refilled_at == [done], "the buffer was restored this time: no refill"



class _RawObservations:
    """Records what the learned reward is given; Pendulum's first two dimensions are cos θ and sin θ."""

    def __init__(self) -> None:
        self.seen: list[np.ndarray] = []

    def reward(self, obs, acts, next_obs):
        self.seen.append(np.concatenate([obs, next_obs], axis=1))
        return np.ones(len(obs))


def test_rl_behind_vecnormalize_resumes_its_statistics_scores_raw_states_and_acts_on_raw_observations(
        tmp_path, monkeypatch):
    monkeypatch.setattr(resumable, "MIN_CHECKPOINT_STEPS", 0)
    algo = AlgoSpec("PPO", 2048, hyperparams={"n_steps": 256, "batch_size": 64}, normalize=True)
    spec, ckpt, reward = get_spec("Pendulum-v1"), tmp_path / "rl", _RawObservations()
    with pytest.raises(_KilledAt):
        train_on_reward(spec, reward, 2048, seed=0, algo=algo, on_progress=_kill_after(1024), checkpoint=ckpt)
    done = resumable.read_json(ckpt / "progress.json")["num_timesteps"]
    saved = VecNormalize.load(str(ckpt / resumable.NORMALIZATION), make_env(spec, 1, 0))
    assert saved.obs_rms.count > done - 1, "the checkpoint holds the statistics of every step so far"

    run = train_on_reward(spec, reward, 2048, seed=0, algo=algo, checkpoint=ckpt)
    assert run.resumed_at == done
    norm = run.policy.normalize_obs.__self__
    assert isinstance(norm, VecNormalize) and not norm.training
    assert norm.obs_rms.count > 2048, "the resume went on from the saved statistics instead of restarting them"
    # The learned reward sits below the normalisation: it scores raw states (cos² + sin² = 1), never normalised ones.
    seen = np.concatenate(reward.seen)
    np.testing.assert_allclose(seen[:, 0] ** 2 + seen[:, 1] ** 2, 1.0, rtol=1e-5)
    np.testing.assert_allclose(seen[:, 3] ** 2 + seen[:, 4] ** 2, 1.0, rtol=1e-5)
    # So does the step tally: it counts the learned +1 of every step, not VecNormalize's scaled reward.
    assert run.tally.steps == run.env_steps and run.tally.reward_sum_live == run.tally.steps
    # Evaluation hands the policy raw observations; it acts as the model does on their normalised form.
    obs = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 4.0], [-1.0, 0.0, -6.0]], dtype=np.float32)
    expected = run.policy.model.predict(norm.normalize_obs(obs), deterministic=True)[0]
    np.testing.assert_allclose(run.policy.act(obs), expected)
    assert not np.allclose(run.policy.model.predict(obs, deterministic=True)[0], expected)


class _Uprightness:
    """A state-dependent reward, so that a resume that lost the envs' states pays otherwise: the first observation."""

    def reward(self, obs, acts, next_obs):
        return np.asarray(obs[:, 0], dtype=np.float64)


def _weights(run) -> dict:
    return {k: v.clone() for k, v in run.policy.model.policy.state_dict().items()}


@pytest.mark.slow
@pytest.mark.parametrize("env_id, protocol, algo, steps", [
    ("CartPole-v1", "paper", AlgoSpec("PPO", 4096, hyperparams={"n_steps": 256, "batch_size": 64}), 4096),
    # The Hopper grid's own setting: PPO behind VecNormalize, a fall bootstrapped as absorbing (`fixed`).
    ("Hopper-v5", "fixed", AlgoSpec("PPO", 4096, n_envs=2, normalize=True,
                                    hyperparams={"n_steps": 128, "batch_size": 64}), 4096),
    ("Pendulum-v1", "paper", AlgoSpec("TD3", 1200, hyperparams={"learning_starts": 200, "batch_size": 64,
                                                                "action_noise_std": 0.1}), 1200),
])
def test_a_killed_rl_run_resumed_equals_the_uninterrupted_run(tmp_path, monkeypatch, env_id, protocol, algo, steps):
    """Bit for bit: the same weights and the same training episodes (the envs go on mid-episode, every RNG draw is
    the uninterrupted run's). Without envs.pkl (the old checkpoints) the same resume is not equal: it is what
    makes the difference."""
    monkeypatch.setattr(resumable, "MIN_CHECKPOINT_STEPS", 0)
    spec = get_spec(env_id).under(protocol)
    whole = train_on_reward(spec, _Uprightness(), steps, seed=3, algo=algo)
    for drop_envs in (False, True):
        ckpt = tmp_path / f"rl-{drop_envs}"
        with pytest.raises(_KilledAt):
            train_on_reward(spec, _Uprightness(), steps, seed=3, algo=algo, on_progress=_kill_after(steps // 2),
                            checkpoint=ckpt)
        done = resumable.read_json(ckpt / "progress.json")["num_timesteps"]
        assert 0 < done < steps and (ckpt / resumable.ENVS).exists()
        if drop_envs:
            (ckpt / resumable.ENVS).unlink()
        resumed = train_on_reward(spec, _Uprightness(), steps, seed=3, algo=algo, checkpoint=ckpt)
        assert resumed.resumed_at == done
        same = (resumed.curve == whole.curve and resumed.tally == whole.tally
                and all(torch.equal(v, _weights(whole)[k]) for k, v in _weights(resumed).items()))
        if drop_envs:
            assert resumed.inexact_at == [done] and not same
        else:
            assert resumed.inexact_at == [] and same, "the resumed run is not the uninterrupted one"


def test_envs_that_no_longer_load_resume_from_a_reset(tmp_path, monkeypatch):
    """A killed run whose saved envs do not unpickle (their code changed since, or a damaged file) continues from a
    reset and records it, rather than failing."""
    import pickle

    from bench.core import snapshot

    monkeypatch.setattr(resumable, "MIN_CHECKPOINT_STEPS", 0)
    spec, ckpt = get_spec("CartPole-v1"), tmp_path / "rl"
    algo = AlgoSpec("PPO", 2048, hyperparams={"n_steps": 128, "batch_size": 64})
    with pytest.raises(_KilledAt):
        train_on_reward(spec, _Survive(), 2048, seed=0, algo=algo, on_progress=_kill_after(1024), checkpoint=ckpt)
    saved = pickle.loads((ckpt / resumable.ENVS).read_bytes())
    inner = pickle.loads(saved["envs"])
    inner["envs"] = b"not a pickle"
    (ckpt / resumable.ENVS).write_bytes(pickle.dumps({**saved, "envs": pickle.dumps(inner)}))
    assert not snapshot.restore(make_env(spec, 1, 0), pickle.dumps(inner))
    run = train_on_reward(spec, _Survive(), 2048, seed=0, algo=algo, checkpoint=ckpt)
    assert run.inexact_at == [saved["num_timesteps"]] and run.env_steps >= 2048


def test_box2d_envs_cannot_be_captured_and_resume_from_a_reset():
    from bench.core import snapshot

    assert snapshot.capture(make_env(get_spec("BipedalWalker-v3"), 1, 0)) is None
    assert snapshot.capture(make_env(get_spec("CartPole-v1"), 1, 0)) is not None
