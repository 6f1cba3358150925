# Hyperparameter presets of the tabular Q-learner (sb3_cv_rl.tabular.QLearner), per env id.
# An env's entry is merged over `default`. Besides the learner's constructor arguments:
#   n_timesteps    env steps of training when --timesteps is not given
#   eval_episodes  greedy evaluation episodes when --eval-episodes is not given
#   checkpoint_every  write a checkpoint (the Q-table, progress) every this many steps, and
#                  at least every 10 minutes, for train.py --resume (0: time only)

default:
  # Tuned on Gymnasium's slippery FrozenLake-v1: per-pair step size 1/n^0.6 averages the
  # random transitions, and a long linear ε schedule visits every pair often enough for
  # the greedy policy to match value iteration's (benchmarks/tabular.py measures it).
  n_timesteps: 120000
  eval_episodes: 1000
  checkpoint_every: 100000
  learning_rate: 1.0
  learning_rate_decay: 0.6
  gamma: 0.99
  exploration: linear
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.05
  exploration_fraction: 0.8

# The book's deterministic map: with alpha = 1 every update is exact, so the table
# reaches value iteration's Q* (gamma 0.9) once every pair has been tried enough.
sb3_cv_rl/FrozenLake-v0:
  n_timesteps: 20000
  eval_episodes: 100
  learning_rate: 1.0
  learning_rate_decay: 0.0
  gamma: 0.9
  exploration: exponential
  exploration_decay: 0.001
  exploration_final_eps: 0.01

sb3_cv_rl/GridWorld-v0:
  n_timesteps: 5000
  eval_episodes: 100
  learning_rate: 1.0
  learning_rate_decay: 0.0
  gamma: 0.9
  exploration: exponential
  exploration_decay: 0.005
  exploration_final_eps: 0.01

FrozenLake8x8-v1:
  # 8x8 slippery: 200-step episodes, four times the states; more steps, same recipe.
  n_timesteps: 600000
