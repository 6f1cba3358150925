env_id: sb3_cv_rl/Driving-v0
algo: dqn
timesteps: 200000
seed: 0
output: runs/driving_teacher/teacher-visible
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
device: cpu
progress: false
checkpoint_every: 20000
replay_checkpoint: true
threads: null
algo_requested: auto
total_timesteps: 200000
policy: MultiInputPolicy
reward_scale: 0.01
double_q: true
eval_every: 10000
eval_every_episodes: 10
choice_episodes: 20
demonstrations: null
auxiliary:
  label: rules-visible-action
  weight: 1.0
  margin: null
torch_threads: 1
hyperparams_overrides:
  auxiliary:
    label: rules-visible-action
    weight: 1.0
sb3_cv_rl_version: 0.1.0
command: benchmarks/driving_agent.py --steps 200k --seeds 0 --agents teacher-visible
  --output runs/driving_teacher --plot /tmp/teacher_0.png
