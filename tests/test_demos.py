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


def test_absorbing_marks_the_transitions_whose_state_repeats_in_every_dimension():
    obs = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 5.0], [2.0, 5.0], [3.0, 3.0]])
    next_obs = np.array([[1.0, 0.0], [2.0, 5.0], [2.0, 5.0], [2.0, 5.0], [3.0, 4.0]])  # the last differs in one dim
    d = demos.Demonstrations(obs, next_obs, np.zeros(5, dtype=np.int64), np.zeros(5), np.zeros(5, dtype=bool),
                             np.zeros(5, dtype=bool), np.array([5]))
    assert d.absorbing.tolist() == [False, False, True, True, False]


def test_fixed_bipedal_walker_baseline_is_absorbing_exactly_after_each_fall():
    """The same random walkers under both protocols: where a `paper` episode ends with a fall at step T, its `fixed`
    twin repeats the terminal state from step T to the horizon (absorbing); a live step is never counted."""
    paper, fixed = (demos.collect_baseline(get_spec("BipedalWalker-v3").under(p), 3, seed=0)
                    for p in ("paper", "fixed"))
    assert not paper.absorbing.any()
    falls = 0
    for live, absorbed in zip(paper.episodes(), fixed.episodes(), strict=True):
        steps = live.stop - live.start
        expected = np.arange(absorbed.stop - absorbed.start) >= steps
        assert fixed.absorbing[absorbed].tolist() == expected.tolist()
        falls += bool(paper.terminated[live][-1])
    assert falls > 0  # a fall is exercised
