import numpy as np
import pytest

from bench.core import demos
from bench.core.envs import get_spec
from bench.core.errors import BenchError

CART = get_spec("CartPole-v1")


def _save_raw(path, **arrays):
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def _arrays(d):
    return {k: getattr(d, k) for k in (*demos.ARRAYS, "episode_lengths")}


def test_expert_demos_are_consistent(cartpole_demos):
    d = cartpole_demos
    assert d.n_episodes == 4 and len(d) == 2000  # the controller balances for all 500 steps
    assert np.all(d.episode_returns == 500)
    assert d.truncated.sum() == 4 and not d.terminated.any()
    assert d.episode_starts.sum() == 4


def test_roundtrip_without_pickle(tmp_path, cartpole_demos):
    path = tmp_path / "d.npz"
    cartpole_demos.save(path)
    with np.load(path, allow_pickle=False) as data:
        assert set(data.files) == {*demos.ARRAYS, "episode_lengths"}
    loaded = demos.load(path, CART)
    for k, v in _arrays(cartpole_demos).items():
        np.testing.assert_array_equal(getattr(loaded, k), v)


def test_episode_starts_accepted_instead_of_lengths(tmp_path, cartpole_demos):
    arrays = _arrays(cartpole_demos)
    arrays.pop("episode_lengths")
    _save_raw(tmp_path / "s.npz", episode_starts=cartpole_demos.episode_starts, **arrays)
    assert demos.load(tmp_path / "s.npz", CART).n_episodes == 4


def test_imitation_trajectories(cartpole_demos):
    trajs = cartpole_demos.to_trajectories()
    assert len(trajs) == 4
    assert len(trajs[0].obs) == len(trajs[0].acts) + 1 == 501


def test_random_baseline_is_short():
    base = demos.collect_baseline(CART, n_episodes=5, seed=0)
    assert base.n_episodes == 5 and base.terminated.sum() == 5
    assert np.mean(base.episode_lengths) < 60


def _bad(cartpole_demos, **changes):
    arrays = _arrays(cartpole_demos)
    arrays.update(changes)
    return arrays


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda a: {"obs": a["obs"][:, :3]}, "obs has shape"),
        (lambda a: {"obs": np.where(np.arange(len(a["obs"]))[:, None] == 5, np.nan, a["obs"])}, "NaN or inf"),
        (lambda a: {"rewards": np.full_like(a["rewards"], np.inf)}, "NaN or inf"),
        (lambda a: {"episode_lengths": np.array([500, 0, 500, 500, 500])}, "has length 0"),
        (lambda a: {"episode_lengths": np.array([500, 500])}, "sum to"),
        (lambda a: {"acts": a["acts"] + 5}, "outside"),
        (lambda a: {"obs": a["obs"][::-1]}, "next_obs"),
    ],
)
def test_malformed_arrays_are_rejected(tmp_path, cartpole_demos, change, message):
    arrays = _bad(cartpole_demos, **change(_arrays(cartpole_demos)))
    _save_raw(tmp_path / "bad.npz", **arrays)
    with pytest.raises(BenchError, match=message):
        demos.load(tmp_path / "bad.npz", CART)


def test_truncated_file(tmp_path, cartpole_demos):
    cartpole_demos.save(tmp_path / "d.npz")
    raw = (tmp_path / "d.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(BenchError, match="truncated or corrupt"):
        demos.load(tmp_path / "cut.npz", CART)


def test_file_needing_pickle(tmp_path, cartpole_demos):
    arrays = _arrays(cartpole_demos)
    arrays["obs"] = np.array([object()] * len(arrays["obs"]), dtype=object)
    with open(tmp_path / "p.npz", "wb") as fh:
        np.savez(fh, allow_pickle=True, **arrays)
    with pytest.raises(BenchError, match="pickle"):
        demos.load(tmp_path / "p.npz", CART)


def test_missing_array(tmp_path, cartpole_demos):
    arrays = _arrays(cartpole_demos)
    arrays.pop("rewards")
    _save_raw(tmp_path / "m.npz", **arrays)
    with pytest.raises(BenchError, match="missing array"):
        demos.load(tmp_path / "m.npz", CART)
