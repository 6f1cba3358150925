env_id: sb3_cv_rl/Pong-v0
algo: dqn
timesteps: null
seed: 0
output: runs/pong4
hyperparams:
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
  policy_kwargs:
    optimizer_kwargs:
      fused: true
env_kwargs: {}
eval_episodes: 20
n_envs: 4
device: auto
progress: false
checkpoint_every: 50000
replay_checkpoint: false
threads: null
algo_requested: auto
total_timesteps: 1000000
policy: CnnPolicy
reward_scale: 1.0
double_q: false
eval_every: 50000
eval_every_episodes: 5
choice_episodes: 0
demonstrations: null
auxiliary: null
train_env_kwargs: null
torch_threads: 2
hyperparams_overrides:
  train_freq: 1
  double_q: false
sb3_cv_rl_version: 0.1.0
command: train.py --env sb3_cv_rl/Pong-v0 --n-envs 4 --hyperparams train_freq=1 double_q=false
  --no-replay-checkpoint --output runs/pong4 --no-progress
