env_id: sb3_cv_rl/Driving-v0
algo: dqn
timesteps: null
seed: 0
output: runs
hyperparams:
  learning_rate: 0.0001
  buffer_size: 100000
  learning_starts: 5000
  batch_size: 64
  gamma: 0.99
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 2000
  exploration_fraction: 0.1
  exploration_final_eps: 0.02
  policy_kwargs:
    features_extractor_class: MultiSensorExtractor
    features_extractor_kwargs:
      cnn: small
    net_arch:
    - 256
env_kwargs: {}
eval_episodes: 20
n_envs: 1
device: auto
progress: false
checkpoint_every: 20000
replay_checkpoint: true
threads: null
algo_requested: auto
total_timesteps: 200000
policy: MultiInputPolicy
reward_scale: 0.01
double_q: true
huber_delta: 20.0
eval_every: 10000
eval_every_episodes: 10
choice_episodes: 20
select_by: mean_return
demonstrations: null
auxiliary:
  label: rules-visible-cautious-action
  weight: 1.0
train_env_kwargs: null
torch_threads: 1
hyperparams_overrides: {}
sb3_cv_rl_version: 0.1.0
command: train.py --env sb3_cv_rl/Driving-v0 --no-progress
