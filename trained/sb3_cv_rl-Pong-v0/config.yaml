env_id: sb3_cv_rl/Pong-v0
algo: dqn
timesteps: null
seed: 0
output: /work/pongn3
hyperparams:
  learning_rate: 0.0001
  buffer_size: 100000
  learning_starts: 10000
  batch_size: 32
  gamma: 0.99
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 1000
  exploration_fraction: 0.1
  exploration_final_eps: 0.01
  optimize_memory_usage: false
  replay_buffer_kwargs:
    handle_timeout_termination: false
    n_steps: 3
    gamma: 0.99
  policy_kwargs:
    optimizer_kwargs:
      fused: true
  n_steps: 3
env_kwargs: {}
eval_episodes: 20
n_envs: 1
device: auto
progress: false
checkpoint_every: 50000
replay_checkpoint: true
threads: null
algo_requested: auto
total_timesteps: 1000000
policy: CnnPolicy
reward_scale: 1.0
double_q: true
eval_every: 50000
eval_every_episodes: 5
torch_threads: 2
hyperparams_overrides:
  n_steps: 3
  optimize_memory_usage: false
sb3_cv_rl_version: 0.1.0
command: train.py --env sb3_cv_rl/Pong-v0 --hyperparams n_steps=3 optimize_memory_usage=false
  --output /work/pongn3 --no-progress
