"""EPIC and ladder agreement (bench/stages/epic.py) against closed forms on a tabular MDP, and the invariances
that make EPIC the right distance for rewards defined up to shaping and scale."""

from __future__ import annotations

import numpy as np
import pytest

from bench.stages.epic import canonical, coverage, epic_distance, ladder_agreement

S, A, GAMMA = 5, 3, 0.9


def _table_reward(table: np.ndarray):
    """A tabular R(s, a, s′); obs holds the state's index in column 0."""
    def reward(obs, acts, next_obs):
        return table[obs[:, 0].astype(int), np.asarray(acts).astype(int).ravel(), next_obs[:, 0].astype(int)]
    return reward


def _every_triple():
    """Every (s, a, s′) once: as transitions, and as a coverage sample whose S, A, S′ are uniform and independent
    (each (a, s′) pair equally often), so the sampled expectations are the exact ones."""
    s, a, s2 = np.meshgrid(np.arange(S), np.arange(A), np.arange(S), indexing="ij")
    return s.reshape(-1, 1).astype(float), a.ravel(), s2.reshape(-1, 1).astype(float)


def _closed_form(table: np.ndarray) -> np.ndarray:
    """C(R)[s, a, s′] = R[s, a, s′] + γ E_{A,S′} R[s′, A, S′] − E_{A,S′} R[s, A, S′] − γ E R[S, A, S′] under
    uniform, independent D_S and D_A."""
    from_state = table.mean(axis=(1, 2))
    return table + GAMMA * from_state[None, None, :] - from_state[:, None, None] - GAMMA * table.mean()


def test_canonical_equals_the_closed_form_on_a_tabular_mdp():
    table = np.random.default_rng(0).normal(size=(S, A, S))
    triples = _every_triple()
    got = canonical(_table_reward(table), *triples, triples, GAMMA)
    assert got == pytest.approx(_closed_form(table).ravel(), abs=1e-12)


@pytest.mark.parametrize("broken", ["no γ on the next state's term", "no constant", "current state's term dropped"])
def test_each_term_of_the_canonical_form_matters(broken):
    """Each term made wrong in turn no longer equals the closed form (so the test above can fail)."""
    table = np.random.default_rng(0).normal(size=(S, A, S))
    from_state = table.mean(axis=(1, 2))
    wrong = {"no γ on the next state's term": table + from_state[None, None, :] - from_state[:, None, None]
             - GAMMA * table.mean(),
             "no constant": table + GAMMA * from_state[None, None, :] - from_state[:, None, None],
             "current state's term dropped": table + GAMMA * from_state[None, None, :] - GAMMA * table.mean()}[broken]
    triples = _every_triple()
    got = canonical(_table_reward(table), *triples, triples, GAMMA)
    assert np.abs(got - wrong.ravel()).max() > 1e-3


def test_epic_of_a_reward_and_its_shaped_rescaled_copy_is_zero_and_of_its_negation_is_one():
    rng = np.random.default_rng(1)
    table = rng.normal(size=(S, A, S))
    potential = rng.normal(size=S) * 5
    shaped = 3.0 * (table + GAMMA * potential[None, None, :] - potential[:, None, None]) + 7.0
    triples = _every_triple()
    assert epic_distance(_table_reward(table), _table_reward(shaped), *triples, triples, GAMMA) == pytest.approx(
        0.0, abs=1e-6)
    assert epic_distance(_table_reward(table), _table_reward(-table), *triples, triples, GAMMA) == pytest.approx(
        1.0, abs=1e-6)
    other = rng.normal(size=(S, A, S))
    assert 0.3 < epic_distance(_table_reward(table), _table_reward(other), *triples, triples, GAMMA) < 0.9
    # canonicalised with another γ than the shaping's, shaping is not removed: the distance is no longer 0
    assert epic_distance(_table_reward(table), _table_reward(shaped), *triples, triples, GAMMA / 2) > 0.05
    # and the Pearson ρ of the raw rewards, without canonicalising, is fooled by the shaping
    raw = np.corrcoef(table.ravel(), shaped.ravel())[0, 1]
    assert np.sqrt((1 - raw) / 2) > 0.1


def test_canonical_of_a_reward_of_vector_states_and_actions_equals_its_expectations_written_out(monkeypatch):
    """Continuous-control shapes: states (n, 3), actions (n, 2) and a reward that reads every column of each,
    non-linearly in (s, a). C(R) equals the definition's expectations written as loops over the coverage draws, also
    when the states are sent to R in blocks of a few (CANONICAL_BLOCK made small). Fails if the actions or next
    states are tiled along the wrong axis (the reward then reads other columns) — the tabular tests above have
    one-column states and one-dimensional actions, so they cannot see that."""
    import bench.stages.epic as epic

    rng = np.random.default_rng(3)
    w_s, w_a, w_n = rng.normal(size=3), rng.normal(size=2), rng.normal(size=3)

    def reward(obs, acts, next_obs):
        assert obs.shape[1] == next_obs.shape[1] == 3 and acts.shape[1:] == (2,)
        return obs @ w_s + np.tanh(acts @ w_a) * (obs[:, 1] - next_obs[:, 2]) + (next_obs @ w_n) ** 2

    states, actions = rng.normal(size=(40, 3)), rng.normal(size=(40, 2))
    cover = coverage(states, actions, seed=1, draws=7)
    obs, acts, next_obs = states[:6], actions[:6], states[10:16]
    s, a, s2 = cover

    def expectation_from(x):  # E_{A, S′}[R(x, A, S′)], one draw at a time
        return np.mean([reward(x[None], a[j][None], s2[j][None])[0] for j in range(len(a))])

    written = np.array([reward(obs[i][None], acts[i][None], next_obs[i][None])[0]
                        + GAMMA * expectation_from(next_obs[i]) - expectation_from(obs[i])
                        - GAMMA * np.mean(reward(s, a, s2)) for i in range(6)])
    assert canonical(reward, obs, acts, next_obs, cover, GAMMA) == pytest.approx(written, abs=1e-10)
    monkeypatch.setattr(epic, "CANONICAL_BLOCK", 15)  # 2 states of 7 draws per call of R
    assert canonical(reward, obs, acts, next_obs, cover, GAMMA) == pytest.approx(written, abs=1e-10)


def test_coverage_is_reproducible_by_its_seed_and_as_long_as_asked_and_as_the_shorter_input():
    states, actions = np.arange(20, dtype=float).reshape(-1, 1), np.arange(10)
    first, again, other = (coverage(states, actions, seed=k) for k in (4, 4, 5))
    assert all(np.array_equal(x, y) for x, y in zip(first, again, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(first, other, strict=True))
    assert [len(x) for x in first] == [10, 10, 10]  # as many actions as there are
    assert [len(x) for x in coverage(actions.reshape(-1, 1).astype(float), np.arange(20), draws=15)] == [10] * 3
    assert [len(x) for x in coverage(states, actions, draws=5)] == [5, 5, 5]


def test_epic_is_undefined_where_either_canonical_reward_is_constant():
    """A constant reward's canonical form is 0 everywhere: no correlation, so no distance (not NaN), on either side."""
    table = np.random.default_rng(2).normal(size=(S, A, S))
    triples = _every_triple()
    flat = _table_reward(np.full((S, A, S), 4.0))
    assert epic_distance(_table_reward(table), flat, *triples, triples, GAMMA) is None
    assert epic_distance(flat, _table_reward(table), *triples, triples, GAMMA) is None


def test_coverage_draws_s_a_and_s_prime_independently():
    states = np.arange(1000, dtype=float).reshape(-1, 1)
    actions = np.arange(1000)
    s, a, s2 = coverage(states, actions, seed=0)
    assert sorted(s[:, 0]) == sorted(s2[:, 0]) == list(range(1000))  # the same states, in other orders
    assert abs(np.corrcoef(s[:, 0], s2[:, 0])[0, 1]) < 0.1 and abs(np.corrcoef(s[:, 0], a)[0, 1]) < 0.1


def test_ladder_agreement_is_one_for_the_same_order_and_minus_one_for_the_reverse():
    true = np.array([10.0, 50.0, 120.0, 300.0, 480.0, 500.0])
    assert ladder_agreement(true, true * 0.01 + 3) == pytest.approx(1.0)
    assert ladder_agreement(true, -true) == pytest.approx(-1.0)
    assert ladder_agreement(true, np.ones(6)) is None
    assert ladder_agreement(np.full(6, 500.0), true) is None  # rungs the true reward does not tell apart
    assert 0 < ladder_agreement(true, np.array([1.0, 2.0, 4.0, 3.0, 5.0, 6.0])) < 1


def test_ladder_diagnostics_order_the_rungs_by_the_reward_they_are_scored_with(cartpole_pd):
    """CartPole's ladder: the PD controller with ε-greedy noise up to the random policy. The true reward orders the
    rungs as their true returns do (τ = 1); its negation reverses them (τ = −1); a constant orders nothing."""
    from bench.core.demos import collect
    from bench.core.envs import get_spec
    from bench.core.policies import RandomPolicy
    from bench.stages.diagnostics import LADDER, ladder_diagnostics, ladder_policy

    spec = get_spec("CartPole-v1")
    space = spec.spaces[1]
    rungs = [collect(ladder_policy(cartpole_pd, RandomPolicy(space, k), space, noise, k), spec, 3,
                     list(range(100 * k, 100 * k + 3))) for k, noise in enumerate(LADDER)]

    class TrueReward:
        def __init__(self, sign):
            self.sign = sign

        def reward(self, obs, acts, next_obs):  # CartPole pays +1 a step: the episode's length
            return self.sign * np.ones(len(obs))

    true = ladder_diagnostics(TrueReward(1.0), rungs, 0.99)
    assert true["ladder_true_return"][0] == 500.0 and true["ladder_true_return"][-1] < 50
    assert true["ladder_learned_return"] == true["ladder_true_return"]
    assert true["ladder_tau"] == pytest.approx(1.0) and true["ladder_tau_discounted"] == pytest.approx(1.0)
    assert ladder_diagnostics(TrueReward(-1.0), rungs, 0.99)["ladder_tau"] == pytest.approx(-1.0)
    assert ladder_diagnostics(TrueReward(0.0), rungs, 0.99)["ladder_tau"] is None


def test_epic_diagnostics_are_zero_for_the_true_reward_up_to_shaping_and_one_for_its_negation(cartpole_pd):
    """Over a CartPole ladder under `fixed` (seals' CartPole: 0 out of bounds), the true reward, written as a function
    of the transition, is at distance 0 from itself rescaled and potential-shaped, and 1 from its negation; the
    written reward equals the recorded one (Pearson 1). Fails if the canonicalisation drops a term (the shaped copy
    is then at a distance) or the coverage is not the ladder's."""
    from bench.core.demos import collect
    from bench.core.envs import get_spec
    from bench.core.policies import RandomPolicy
    from bench.core.true_rewards import observed_true_reward
    from bench.stages.diagnostics import epic_diagnostics, ladder_policy

    spec = get_spec("CartPole-v1").under("fixed")
    space = spec.spaces[1]
    rungs = [collect(ladder_policy(cartpole_pd, RandomPolicy(space, k), space, noise, k), spec, 2,
                     [10 * k, 10 * k + 1]) for k, noise in enumerate((0.0, 0.5, 1.0))]
    true = observed_true_reward("CartPole-v1", "fixed")

    class Model:
        def __init__(self, fn):
            self.reward = fn

    def potential(s):
        return 3.0 * s[:, 0] - s[:, 2] ** 2

    shaped = Model(lambda o, a, n: 2.5 * true.reward(o, a, n) + GAMMA * potential(n) - potential(o))
    same = epic_diagnostics(shaped, rungs, true, GAMMA)
    assert same["epic_distance"] == pytest.approx(0.0, abs=1e-4)  # √((1 − ρ)/2): ρ to 1e-8
    assert same["epic_true_reward_exact"] and same["epic_true_reward_pearson"] == pytest.approx(1.0)
    assert epic_diagnostics(Model(lambda o, a, n: -true.reward(o, a, n)), rungs, true, GAMMA)[
        "epic_distance"] == pytest.approx(1.0, abs=1e-4)
    unshaped_gamma = epic_diagnostics(shaped, rungs, true, GAMMA / 2)["epic_distance"]
    assert unshaped_gamma > 0.05  # shaping at another γ is not removed: the potential term matters


def _episodes(*episodes: list[tuple[int, bool]]):
    """Demonstrations whose steps are (state id, absorbing?): an absorbing step repeats its state, as `fixed`'s
    absorbing wrapper repeats the terminal observation."""
    from bench.core.demos import Demonstrations

    obs, next_obs = [], []
    for ep in episodes:
        for k, (state, absorbed) in enumerate(ep):
            obs.append([float(state)])
            next_obs.append([float(state)] if absorbed else [float(ep[k + 1][0]) if k + 1 < len(ep) else -1.0])
    n = len(obs)
    return Demonstrations(obs=np.array(obs), next_obs=np.array(next_obs), acts=np.zeros((n, 1)),
                          rewards=np.zeros(n), terminated=np.zeros(n, bool), truncated=np.zeros(n, bool),
                          episode_lengths=np.array([len(ep) for ep in episodes]))


def test_the_ladders_falls_are_paid_the_reward_of_each_terminal_state_at_its_first_absorbing_step():
    """The expert rung: one episode, 3 live steps at 2 and a fall into state 9, paid 50 there. The next rung: an
    episode that falls into state 7 after 2 live steps (7 at the first absorbing step, then 9, 9: the action-
    dependent reward of the steps after), and one that never falls. The falls are paid (50 + 7)/2 = 28.5, the
    expert's live steps 2: taking the last absorbing step's reward (29.5), the mean over all absorbing steps, or
    counting the expert's absorbing step as live (14) fails it."""
    from bench.stages.diagnostics import fall_diagnostics

    expert = _episodes([(0, False), (1, False), (2, False), (9, True)])
    noisy = _episodes([(3, False), (4, False), (7, True), (7, True), (7, True)], [(5, False), (6, False), (8, False)])
    rewards = [np.array([2.0, 2.0, 2.0, 50.0]), np.array([1.0, 1.0, 7.0, 9.0, 9.0, 1.0, 1.0, 1.0])]
    assert fall_diagnostics([expert, noisy], rewards) == {"ladder_falls": 2, "ladder_fall_reward": 28.5,
                                                          "ladder_expert_live_reward": 2.0}
    never = _episodes([(0, False), (1, False)])
    assert fall_diagnostics([never, never], [np.ones(2), np.ones(2)]) == {
        "ladder_falls": 0, "ladder_fall_reward": None, "ladder_expert_live_reward": None}


class _Constant:
    """An "expert" that always takes `action`."""

    def __init__(self, action):
        self.action = np.asarray(action)

    def act(self, obs):
        return np.tile(self.action, (len(obs),) + (1,) * self.action.ndim)


def test_the_continuous_ladder_adds_gaussian_noise_growing_with_the_rung_and_ends_at_the_random_policy():
    """Box actions in [−1, 3] (half range 2), an expert at 1 (the centre): rung 0 is the expert exactly, each noisy
    rung's action std is its noise × the half range (clipping aside, so the small rungs are checked closely), the
    last rung is the random policy itself, and a rung's seed fixes its draws. Fails if the noisy rungs act as the
    expert, drop the range's scale, or the last rung is a noise of scale 1 instead of the random policy."""
    import gymnasium as gym

    from bench.core.policies import RandomPolicy
    from bench.stages.diagnostics import LADDER, ladder_policy

    space = gym.spaces.Box(-1.0, 3.0, (2,), dtype=np.float32)
    expert, random, obs = _Constant([1.0, 1.0]), RandomPolicy(space, 0), np.zeros((20_000, 1))
    rungs = [ladder_policy(expert, random, space, noise, 7) for noise in LADDER]
    assert np.array_equal(rungs[0].act(obs[:5]), expert.act(obs[:5])) and rungs[-1] is random
    for noise, rung in zip(LADDER[1:3], rungs[1:3], strict=True):
        assert rung.act(obs).std(axis=0) == pytest.approx([noise * 2.0] * 2, rel=0.03)
    stds = [rung.act(obs).std() for rung in rungs[1:-1]]
    assert stds == sorted(stds)
    for rung in rungs[1:-1]:  # the wide rungs' noise reaches past the box on both sides: clipped into it
        acted = rung.act(obs)
        assert acted.min() >= -1.0 and acted.max() <= 3.0 and acted.dtype == space.dtype
    again = ladder_policy(expert, random, space, 0.25, 7).act(obs[:50])
    assert np.array_equal(again, ladder_policy(expert, random, space, 0.25, 7).act(obs[:50]))
    assert not np.array_equal(again, ladder_policy(expert, random, space, 0.25, 8).act(obs[:50]))


def test_a_discrete_rungs_epsilon_greedy_draws_are_fixed_by_its_seed():
    import gymnasium as gym

    from bench.core.policies import RandomPolicy
    from bench.stages.diagnostics import ladder_policy

    space, obs = gym.spaces.Discrete(4), np.zeros((200, 1))

    def rung(seed):
        return ladder_policy(_Constant(0), RandomPolicy(space, 0), space, 0.5, seed).act(obs)

    assert np.array_equal(rung(3), rung(3)) and not np.array_equal(rung(3), rung(4))
    assert 0.3 < (rung(3) != 0).mean() < 0.45  # ε 0.5, and a random action is the expert's one time in 4


def _rung(obs, acts, next_obs, rewards, lengths):
    from bench.core.demos import Demonstrations

    n = len(obs)
    return Demonstrations(obs=np.asarray(obs, float), next_obs=np.asarray(next_obs, float),
                          acts=np.asarray(acts, float), rewards=np.asarray(rewards, float),
                          terminated=np.zeros(n, bool), truncated=np.zeros(n, bool),
                          episode_lengths=np.asarray(lengths))


def test_the_ladders_learned_returns_are_the_rewards_of_each_rungs_own_transitions():
    """A reward that reads the state, the action and the next state: each rung's learned return is the mean over its
    episodes of the sum of r(s, a, s′) on its own transitions, discounted from each episode's start. Fails if the
    action or next state is not passed to the reward."""
    from bench.stages.diagnostics import ladder_diagnostics

    class Model:
        def reward(self, obs, acts, next_obs):
            return obs[:, 0] + 10 * acts[:, 0] + 100 * next_obs[:, 0]

    top = _rung([[1.0], [2.0], [3.0]], [[1.0], [1.0], [0.0]], [[2.0], [3.0], [4.0]], [5, 5, 5], [3])
    low = _rung([[0.0], [0.0]], [[0.0], [2.0]], [[0.0], [1.0]], [1, 2], [1, 1])
    got = ladder_diagnostics(Model(), [top, low], 0.5)
    # top: 211 + 312 + 403 (one episode); low: episodes of 0 and 120
    assert got["ladder_true_return"] == [15.0, 1.5]
    assert got["ladder_learned_return"] == pytest.approx([926.0, 60.0])
    assert got["ladder_discounted_return"] == pytest.approx([211 + 0.5 * 312 + 0.25 * 403, 60.0])
    assert got["ladder_tau"] == pytest.approx(1.0)


def test_epic_diagnostics_read_the_state_and_action_and_have_no_fidelity_where_either_reward_is_flat():
    """A true reward of the state and the action (exact): a shaped, rescaled copy is at distance 0, the same on a
    second call (fixed draws), and the written reward's Pearson with the recorded one is 1; where the recorded reward
    or the written one is constant on the ladder, there is no Pearson (None, not NaN)."""
    from bench.core.true_rewards import ObservedTrueReward
    from bench.stages.diagnostics import epic_diagnostics

    rng = np.random.default_rng(0)
    obs, acts, next_obs = rng.normal(size=(300, 2)), rng.normal(size=(300, 1)), rng.normal(size=(300, 2))

    def true_fn(o, a, n):
        return o[:, 0] * a[:, 0] - o[:, 1]

    rungs = [_rung(obs[:150], acts[:150], next_obs[:150], true_fn(obs[:150], acts[:150], next_obs[:150]), [150]),
             _rung(obs[150:], acts[150:], next_obs[150:], true_fn(obs[150:], acts[150:], next_obs[150:]), [150])]

    class Model:
        def reward(self, o, a, n):
            return 2.0 * true_fn(o, a, n) + GAMMA * n[:, 1] ** 2 - o[:, 1] ** 2

    true = ObservedTrueReward(true_fn, True, "")
    got = epic_diagnostics(Model(), rungs, true, GAMMA)
    assert got["epic_distance"] == pytest.approx(0.0, abs=1e-4) and got["epic_true_reward_pearson"] == pytest.approx(1.0)
    class Other:
        def reward(self, o, a, n):
            return true_fn(o, a, n) + np.sin(3 * o[:, 0])

    other = epic_diagnostics(Other(), rungs, true, GAMMA)["epic_distance"]
    assert 0.05 < other == epic_diagnostics(Other(), rungs, true, GAMMA)["epic_distance"]  # the same draws each call
    flat_recorded = [_rung(d.obs, d.acts, d.next_obs, np.ones(len(d.obs)), [150]) for d in rungs]
    assert epic_diagnostics(Model(), flat_recorded, true, GAMMA)["epic_true_reward_pearson"] is None
    flat_written = ObservedTrueReward(lambda o, a, n: np.ones(len(o)), False, "constant")
    assert epic_diagnostics(Model(), rungs, flat_written, GAMMA)["epic_true_reward_pearson"] is None
