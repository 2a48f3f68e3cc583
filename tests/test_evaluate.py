import numpy as np

from bench.core.envs import get_spec
from bench.core.policies import RandomPolicy
from bench.core.seeding import DEMO_SEED_BASE, EVAL_SEED_BASE, episode_seeds
from bench.stages.evaluate import evaluate

CART = get_spec("CartPole-v1")


def test_expert_scores_500(cartpole_pd):
    result = evaluate(cartpole_pd, CART, 6, seed=0)
    assert result.mean == 500 and len(result.returns) == 6


def test_random_policy_scores_like_the_paper():
    result = evaluate(RandomPolicy(CART.spaces[1], 0), CART, 100, seed=0)
    assert 15 < result.mean < 30  # paper Table 1: 22.50


def test_same_seed_same_numbers_other_seed_other_numbers():
    a = evaluate(RandomPolicy(CART.spaces[1], 0), CART, 20, seed=0)
    b = evaluate(RandomPolicy(CART.spaces[1], 0), CART, 20, seed=0)
    c = evaluate(RandomPolicy(CART.spaces[1], 1), CART, 20, seed=1)
    np.testing.assert_array_equal(a.returns, b.returns)
    assert not np.array_equal(a.returns, c.returns)


def test_eval_and_demo_seeds_never_overlap():
    for seed in range(3):
        assert not set(episode_seeds(EVAL_SEED_BASE, seed, 1000)) & set(episode_seeds(DEMO_SEED_BASE, seed, 1000))


class _OnePerStep:
    """The learned reward of a survival task: +1 on every transition."""

    def reward(self, obs, acts, next_obs):
        return np.ones(len(obs))


def test_learned_return_scores_the_same_episodes_with_the_learned_reward(cartpole_pd):
    plain = evaluate(RandomPolicy(CART.spaces[1], 0), CART, 20, seed=0)
    scored = evaluate(RandomPolicy(CART.spaces[1], 0), CART, 20, seed=0, reward=_OnePerStep(), gamma=0.9)
    np.testing.assert_array_equal(scored.returns, plain.returns)  # recording the states changes nothing
    np.testing.assert_allclose(scored.learned_returns, (1 - 0.9**plain.lengths) / (1 - 0.9))
    assert plain.learned_returns is None and plain.terminated.all()  # a random policy drops the pole
    expert = evaluate(cartpole_pd, CART, 3, seed=0)
    assert not expert.terminated.any() and "terminated" in expert.to_dict()  # 500 steps: truncated


class _Push:
    """Every actuator at +1: the hopper falls early and, under `fixed`, lies unhealthy until the time limit."""

    def __init__(self, n_act: int) -> None:
        self.n_act = n_act

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.ones((len(obs), self.n_act), dtype=np.float32)


def test_evaluation_sums_the_healthy_bonus_each_episode_paid_so_the_rest_is_forward_progress_and_control():
    """Under `fixed` a fallen hopper's episode absorbs to step 1000 unpaid: the bonus summed from the step info is
    then fewer than the episode's steps, and return − bonus is exactly what the env paid for moving forward and
    charged for control (each live step's info, summed by hand over the same seeded episodes; an absorbing step
    pays nothing and reports no terms)."""
    spec = get_spec("Hopper-v5").under("fixed")
    policy = _Push(spec.spaces[1].shape[0])
    result = evaluate(policy, spec, 2, seed=0)
    for i, seed in enumerate(result.seeds):
        env = spec.make()
        obs, _ = env.reset(seed=seed)
        survive = progress = 0.0
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.act(obs[None])[0])
            survive += info.get("reward_survive", 0.0)
            progress += info.get("reward_forward", 0.0) + info.get("reward_ctrl", 0.0)
            done = terminated or truncated
        assert result.survival_paid[i] == np.float64(survive) and 0 < survive < result.lengths[i] == 1000
        assert np.isclose(result.returns[i] - result.survival_paid[i], progress, rtol=0, atol=1e-9)
    assert evaluate(RandomPolicy(CART.spaces[1], 0), CART, 2, seed=0).survival_paid is None  # no bonus to sum
    assert "survival_paid" in result.to_dict() and "survival_paid" not in evaluate(
        RandomPolicy(CART.spaces[1], 0), CART, 2, seed=0).to_dict()


def test_evaluation_counts_the_steps_each_episode_spent_absorbing():
    """A random BipedalWalker falls; under `fixed` it then absorbs to the horizon. Same seed, same actions (a fresh
    random policy per episode: one shared by episodes in parallel would draw differently once one ends): the
    absorbing steps are the horizon less the step of the fall under `paper`, which has none. Seed 2's walker never
    falls (it kneels to the time limit): no absorbing step."""
    walker = get_spec("BipedalWalker-v3")
    for seed in range(3):
        paper = evaluate(RandomPolicy(walker.spaces[1], seed), walker, 1, seed=seed)
        fixed = evaluate(RandomPolicy(walker.spaces[1], seed), walker.under("fixed"), 1, seed=seed)
        assert paper.terminated.tolist() == [seed != 2] and not paper.absorbing_steps.any()
        assert fixed.lengths.tolist() == [1600] and fixed.returns.tolist() == paper.returns.tolist()
        assert fixed.absorbing_steps.tolist() == (1600 - paper.lengths).tolist()
        assert fixed.to_dict()["absorbing_steps"] == fixed.absorbing_steps.tolist()
