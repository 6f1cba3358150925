# Hyperparameter presets of SB3's DQN, per env id. An env's entry is merged over `default`.
# Besides DQN's constructor arguments:
#   n_timesteps    env steps of training when --timesteps is not given
#   eval_episodes  deterministic evaluation episodes when --eval-episodes is not given
#   policy         "auto" picks MlpPolicy (vectors), CnnPolicy (images), MultiInputPolicy (Dict)
#   reward_scale   the learner sees reward * reward_scale (progress.csv and evaluation keep the
#                  env's own rewards)
#   double_q       Double-DQN targets (sb3_cv_rl.policies.DoubleDQN; saves load with DQN.load)
#   huber_delta    the TD loss's Huber threshold, in the learner's reward units (default 1, as
#                  SB3's DQN): a TD error beyond it pulls no harder than one at it; with
#                  double_q, demonstrations or auxiliary only
#   advantage_learning  alpha in [0, 1): every action's TD target less alpha times its gap to
#                  the best action on the target network (Bellemare et al. 2016; default 0);
#                  with double_q, demonstrations or auxiliary only
#   eval_every     every this many steps, play eval_every_episodes deterministic episodes and
#                  keep the best model as best_model.zip (0: off); the final evaluation then
#                  plays best_model.zip
#   choice_episodes with eval_every: after the last step, play best_model.zip and the last
#                  model on this many more episodes, apart from all others, and keep the one
#                  with the higher select_by figure as best_model.zip (0: off)
#   select_by      what eval_every and choice_episodes rank models by: mean_return (default)
#                  or driving_score, CARLA's leaderboard score of envs that report route
#                  completion and collisions (route completion times 0.6 for a collision with a
#                  car, 0.5 with a walker, 0.65 with anything else)
#   checkpoint_every  write a checkpoint (model, replay buffer, progress) every this many
#                  steps, and at least every 10 minutes, for train.py --resume (0: time only)
#   demonstrations a teacher drives first and DQN learns from its drives too (DQfD, Double-DQN
#                  targets): a mapping of teacher, steps, pretrain_steps, fraction, margin,
#                  margin_weight (sb3_cv_rl/training/demonstrations.py); null: none
#   auxiliary      the training envs label every observation with what the simulator knows
#                  and DQN's features also learn to predict it (AuxiliaryDQN, Double-DQN
#                  targets): a mapping of label, weight and, for action labels, margin,
#                  teacher_drives; balance for any (sb3_cv_rl/training/auxiliary.py); null: none
#   train_env_kwargs env arguments for the training envs only, over the run's env_kwargs
#                  (e.g. {number_of_vehicles: 20}: more traffic to learn from); the
#                  evaluations play the env without them. They must not change the spaces.
#   n_envs         copies of the training env acting in one batch when --n-envs is not given
#                  (default 1); SB3 counts train_freq and gradient_steps per step of all of them
# Classes are named as strings: policy_kwargs.features_extractor_class (MultiSensorExtractor,
# CombinedExtractor, ...) and replay_buffer_class (Dict observations default to
# LeanDictReplayBuffer, which stores each observation once).

default:
  n_timesteps: 100000
  eval_episodes: 10
  policy: auto
  reward_scale: 1.0
  double_q: false
  huber_delta: 1.0
  advantage_learning: 0.0
  eval_every: 0
  eval_every_episodes: 10
  select_by: mean_return
  choice_episodes: 0
  checkpoint_every: 25000
  demonstrations: null
  auxiliary: null
  train_env_kwargs: null
  learning_rate: 0.0001
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 32
  gamma: 0.99
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 1000
  exploration_fraction: 0.1
  exploration_final_eps: 0.05

CartPole-v1:
  # rl-zoo3's preset with changes measured in benchmarks/cartpole.py: the learning rate falls
  # linearly from 1e-3 to 0 over 100,000 steps (over rl-zoo3's 50,000, seed 0 was still
  # learning when the rate ran out: best evaluation 407), batches are twice as large, and the
  # best of twenty periodic evaluations is kept and evaluated.
  n_timesteps: 100000
  eval_every: 5000
  eval_every_episodes: 10
  policy: MlpPolicy
  learning_rate: "linear:0.001"
  batch_size: 128
  buffer_size: 100000
  learning_starts: 1000
  gamma: 0.99
  target_update_interval: 10
  train_freq: 256
  gradient_steps: 128
  exploration_fraction: 0.16
  exploration_final_eps: 0.04
  policy_kwargs:
    net_arch: [256, 256]

# The driving world: camera and LIDAR images through MultiSensorExtractor's small CNNs, the
# state vector through an MLP, Double-DQN targets at a learning rate of 1e-4 (plain DQN at 3e-4
# peaked at 85k steps and then fell apart; Double DQN with 3e-4 falling linearly to 0 ended
# lower, see docs). The best of the periodic 10-episode evaluations is kept, or the last model
# where it drives better on 20 fresh episodes after the last step (benchmarks/model_choice.py:
# over 8 finished runs the kept model drove as well as the best one in 7 and better in 1).
# gym-carla's reward is about 8 a step and -200 for a collision; reward_scale 0.01 keeps the
# Q-values near 10 for Huber's loss. 24.6 KB a transition stored once (LeanDictReplayBuffer):
# 100,000 transitions take 2.5 GB. Every training state is labelled with the action of the cautious
# rules driver that reacts only to the cars its images show (rules-visible-cautious-action), and
# DQfD's large margin (0.8) ranks that action first on the Q-values (AuxiliaryDQN, the label at
# training time only). The TD loss's Huber threshold is 20 instead of 1, so a collision's TD error,
# and its size, reach the learner. On six sets of 20 evaluation episodes per seed, seeds 0, 1, 2:
# route completion 0.872, 0.867, 0.831 with 30, 29, 36 collisions in 120 episodes, where the
# rules-visible labels with SB3's threshold of 1 gave 0.858, 0.827, 0.825 with 35, 39, 37
# (benchmarks/driving_agent.py, agents teacher-visible-cautious-huber-20, teacher-visible).
sb3_cv_rl/Driving-v0:
  n_timesteps: 200000
  eval_episodes: 20
  policy: MultiInputPolicy
  reward_scale: 0.01
  double_q: true
  eval_every: 10000
  eval_every_episodes: 10
  choice_episodes: 20
  checkpoint_every: 20000
  learning_rate: 0.0001
  buffer_size: 100000
  learning_starts: 5000
  batch_size: 64
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 2000
  exploration_fraction: 0.1
  exploration_final_eps: 0.02
  huber_delta: 20
  auxiliary: {label: rules-visible-cautious-action, weight: 1.0}
  policy_kwargs:
    features_extractor_class: MultiSensorExtractor
    features_extractor_kwargs:
      cnn: small
    net_arch: [256]

# highway-env behind the driving world's Dict (sb3_cv_rl/Highway-v0, highway-fast-v0 by default):
# highway-env's own SB3 DQN recipe (scripts/sb3_highway_dqn.py: 20,000 steps, lr 5e-4, buffer
# 15,000, learning from step 200, gamma 0.8, target network every 50 steps, train every step,
# SB3's default epsilon: 1 to 0.05 over the first 10 %) with MultiSensorExtractor in place of its MLP on Kinematics; compared side by side in
# benchmarks/highway_agent.py.
sb3_cv_rl/Highway-v0:
  n_timesteps: 20000
  eval_episodes: 20
  policy: MultiInputPolicy
  checkpoint_every: 10000
  learning_rate: 0.0005
  buffer_size: 15000
  learning_starts: 200
  batch_size: 32
  gamma: 0.8
  train_freq: 1
  gradient_steps: 1
  target_update_interval: 50
  exploration_fraction: 0.1
  exploration_final_eps: 0.05
  policy_kwargs:
    features_extractor_class: MultiSensorExtractor
    features_extractor_kwargs:
      cnn: small
    net_arch: [256, 256]

# 256-pixel sensors: about 393 KB a transition stored once (LeanDictReplayBuffer), so 5,000
# transitions take about 2 GB.
sb3_cv_rl/DrivingBook-v0:
  n_timesteps: 100000
  policy: MultiInputPolicy
  buffer_size: 5000
  learning_starts: 1000
  exploration_fraction: 0.2

# Pong from the book's 80x80 frames, 4 stacked (sb3_cv_rl/Pong-v0). rl-zoo3's Atari settings
# (plain DQN targets, Huber loss, a gradient step every 4 env steps, target network every 1,000
# steps: the book's "fixed targets", epsilon falling linearly to 0.01) with a sample budget cut
# for a CPU: learning starts at 10,000 steps instead of 100,000, epsilon reaches 0.01 after
# 100,000 of 1,000,000 steps, and 3-step returns. 4 envs act in one batch (n_envs: 4; SB3's
# train_freq counts steps of all 4, so train_freq: 1 is still a gradient step every 4 env
# steps): with plain DQN targets 1.36x the steps/s of one env with Double DQN targets
# (benchmarks/atari_speed.py, 2026-12-22). With --n-envs 1, give train_freq=4.
# LeanReplayBuffer stores each frame stack once, with the n-step returns: 25.6 KB a transition,
# 2.56 GB for 100,000, where SB3's NStepReplayBuffer (the same samples) keeps every next stack
# apart, 5.12 GB. A Pong game ends at 21 points long before ALE's 108,000-frame limit,
# so time-limit ends need no bootstrapping (handle_timeout_termination: false).
sb3_cv_rl/Pong-v0:
  n_timesteps: 1000000
  eval_episodes: 20
  policy: CnnPolicy
  n_envs: 4
  eval_every: 50000
  eval_every_episodes: 5
  checkpoint_every: 50000
  learning_rate: 0.0001
  buffer_size: 100000
  learning_starts: 10000
  batch_size: 32
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  target_update_interval: 1000
  exploration_fraction: 0.1
  exploration_final_eps: 0.01
  n_steps: 3
  replay_buffer_class: LeanReplayBuffer
  replay_buffer_kwargs:
    handle_timeout_termination: false
  # torch's fused Adam: one kernel for all parameters instead of a few per tensor, a shorter
  # gradient step on a CPU (docs/performance.md)
  policy_kwargs:
    optimizer_kwargs:
      fused: true
