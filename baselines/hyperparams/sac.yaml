# SAC hyperparameters, rl-baselines3-zoo style: one entry per env id (or the mix name), with
# `default` for any GreenSpray id not listed. Every key other than n_timesteps, n_envs, policy and
# normalize goes to stable_baselines3.SAC. Observations are normalised (running mean and variance,
# saved with the model); rewards are not (off-policy targets would drift with the statistics).
# Small networks keep the shipped zip (actor, two critics, their targets and optimisers) a few
# hundred KB and the gradient steps affordable on a 2-core CPU.

mix:
  n_timesteps: 60000
  n_envs: 1
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
  learning_rate: 7.3e-4
  buffer_size: 100000
  learning_starts: 5000
  batch_size: 256
  tau: 0.01
  gamma: 0.99
  train_freq: 16         # 16 steps per noise draw (gSDE) and 16 gradient steps after them
  gradient_steps: 16
  ent_coef: auto
  use_sde: true          # smooth state-dependent exploration (see ppo.yaml on the jerk terms)
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3.0}

GreenSpray/Greenhouse-v0:
  n_timesteps: 50000
  n_envs: 1
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
  learning_rate: 7.3e-4
  buffer_size: 100000
  learning_starts: 5000
  batch_size: 256
  tau: 0.01
  gamma: 0.99
  train_freq: 16         # 16 steps per noise draw (gSDE) and 16 gradient steps after them
  gradient_steps: 16
  ent_coef: auto
  use_sde: true          # smooth state-dependent exploration (see ppo.yaml on the jerk terms)
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3.0}

default:
  n_timesteps: 100000
  n_envs: 1
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
  learning_rate: 7.3e-4
  buffer_size: 100000
  learning_starts: 5000
  batch_size: 256
  tau: 0.01
  gamma: 0.99
  train_freq: 16         # 16 steps per noise draw (gSDE) and 16 gradient steps after them
  gradient_steps: 16
  ent_coef: auto
  use_sde: true          # smooth state-dependent exploration (see ppo.yaml on the jerk terms)
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3.0}
