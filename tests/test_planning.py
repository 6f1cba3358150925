"""Value iteration and policy evaluation against values computed by hand."""

from __future__ import annotations

from collections import deque

import gymnasium as gym
import numpy as np
import pytest

from sb3_cv_rl.tabular import greedy_policy, policy_evaluation, transition_arrays, value_iteration


def test_book_grid_world_optimal_values():
    env = gym.make("sb3_cv_rl/GridWorld-v0")
    V, Q = value_iteration(env, gamma=0.9)
    np.testing.assert_allclose(V.reshape(2, 3), [[0.81, 0.9, 1.0], [0.9, 1.0, 0.0]], atol=1e-9)
    assert Q.shape == (6, 4)
    # from the top-right cell: down reaches the goal (+1), left goes back (0.9 * 0.9)
    np.testing.assert_allclose(Q[2], [0.81, 1.0, 0.9, 0.9], atol=1e-9)


def shortest_distances(desc: np.ndarray) -> dict[int, int]:
    """Moves from each cell to the goal, walking only on S/F cells (BFS backwards)."""
    rows, cols = desc.shape
    goal = int(np.flatnonzero(desc.ravel() == b"G")[0])
    distance = {goal: 0}
    queue = deque([goal])
    while queue:
        cell = queue.popleft()
        r, c = divmod(cell, cols)
        for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):
            nr, nc = r + dr, c + dc
            if 0 <= nr < rows and 0 <= nc < cols and desc[nr, nc] in (b"S", b"F"):
                neighbour = nr * cols + nc
                if neighbour not in distance:
                    distance[neighbour] = distance[cell] + 1
                    queue.append(neighbour)
    return distance


@pytest.mark.parametrize("env_id", ["sb3_cv_rl/FrozenLake-v0", "sb3_cv_rl/GridWorld-v0"])
def test_deterministic_maps_value_is_gamma_to_distance_minus_one(env_id):
    env = gym.make(env_id)
    gamma = 0.9
    V, _ = value_iteration(env, gamma=gamma)
    for cell, distance in shortest_distances(env.unwrapped.desc).items():
        expected = 0.0 if distance == 0 else gamma ** (distance - 1)
        assert V[cell] == pytest.approx(expected, abs=1e-9)
    holes = np.flatnonzero(env.unwrapped.desc.ravel() == b"H")
    assert np.all(V[holes] == 0.0)


def test_slippery_frozen_lake_start_value_and_bellman_optimality():
    env = gym.make("FrozenLake-v1")
    V, Q = value_iteration(env, gamma=0.99)
    assert V[0] == pytest.approx(0.542, abs=1e-3)
    T, R, D = transition_arrays(env)
    backup = np.einsum("ijk,ijk->ij", T, R + 0.99 * (1 - D) * V)
    np.testing.assert_allclose(Q, backup, atol=1e-8)
    np.testing.assert_allclose(V, Q.max(axis=1), atol=1e-8)


def test_policy_evaluation_history_matches_hand_sweeps():
    env = gym.make("sb3_cv_rl/GridWorld-v0")
    uniform = np.full((6, 4), 0.25)
    V, history = policy_evaluation(env, uniform, gamma=0.9, return_history=True)
    np.testing.assert_array_equal(history[0], np.zeros(6))
    # sweep 1: only the cells next to the goal expect a reward, 1/4 of the moves reach it
    np.testing.assert_allclose(history[1], [0, 0, 0.25, 0, 0.25, 0])
    # sweep 2 at the top-middle cell: right and down lead to cells worth 0.25
    assert history[2][1] == pytest.approx(0.9 * (0.25 + 0.25) / 4)
    np.testing.assert_allclose(history[-1], V)
    # a fixed point: one more backup does not change it
    T, R, D = transition_arrays(env)
    np.testing.assert_allclose(np.sum(uniform * np.einsum("ijk,ijk->ij", T, R + 0.9 * (1 - D) * V), 1), V, atol=1e-8)


def test_policy_evaluation_of_optimal_policy_equals_optimal_values():
    env = gym.make("FrozenLake-v1")
    V_star, Q_star = value_iteration(env, gamma=0.95)
    V_pi = policy_evaluation(env, greedy_policy(Q_star), gamma=0.95)
    np.testing.assert_allclose(V_pi, V_star, atol=1e-6)


def test_limited_sweeps_and_bad_input():
    env = gym.make("sb3_cv_rl/GridWorld-v0")
    _, history = policy_evaluation(env, np.full((6, 4), 0.25), gamma=0.9, max_iterations=3, return_history=True)
    assert len(history) == 4
    with pytest.raises(ValueError, match="shape"):
        policy_evaluation(env, np.zeros(5), gamma=0.9)
    with pytest.raises(ValueError, match="no transition model"):
        value_iteration(gym.make("CartPole-v1"))


def test_finite_horizon_success_under_the_time_limit():
    env = gym.make("FrozenLake-v1")
    V_limit, _ = value_iteration(env, gamma=1.0, horizon=100)
    V_unlimited, _ = value_iteration(env, gamma=1.0, tol=1e-12)
    assert V_limit[0] == pytest.approx(0.744, abs=1e-3)
    assert V_unlimited[0] == pytest.approx(14 / 17, abs=1e-6)  # 0.8235...
    # the greedy policy of gamma = 0.99, followed for 100 steps
    _, Q = value_iteration(env, gamma=0.99)
    success = policy_evaluation(env, greedy_policy(Q), gamma=1.0, tol=0.0, max_iterations=100)
    assert 0.73 < success[0] <= V_limit[0]
    V_short, _ = value_iteration(gym.make("sb3_cv_rl/GridWorld-v0"), gamma=1.0, horizon=2)
    assert V_short[0] == 0.0 and V_short[1] == 1.0  # the start is 3 moves away
