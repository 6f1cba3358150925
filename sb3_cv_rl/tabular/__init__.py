"""Tabular learning and exact planning for Discrete×Discrete environments."""

from sb3_cv_rl.tabular.exploration import ExponentialDecay, LinearDecay
from sb3_cv_rl.tabular.planning import greedy_policy, policy_evaluation, transition_arrays, value_iteration
from sb3_cv_rl.tabular.q_learner import QLearner

__all__ = [
    "ExponentialDecay",
    "LinearDecay",
    "QLearner",
    "greedy_policy",
    "policy_evaluation",
    "transition_arrays",
    "value_iteration",
]
