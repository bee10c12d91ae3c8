# SAC hyperparameters, rl-baselines3-zoo style: one entry per env id (or the mix name), with
# `default` for any GreenSpray id not listed. Every key other than n_timesteps, n_envs, policy and
# normalize goes to stable_baselines3.SAC. Observations are normalised (running mean and variance,
# saved with the model); rewards are not (off-policy targets would drift with the statistics).
# Small networks keep the shipped zip (actor, two critics, their targets and optimisers) a few
# hundred KB and the gradient steps affordable on a 2-core CPU.
#
# Second session (the `mix` entry): the reward weights of ppo.yaml's mix (env_kwargs: the jerk term
# at 0.005, see the reasons there) and plain SAC exploration (no gSDE: the first run's gSDE with
# log_std_init -3 barely moved the cart in 60k steps; with the jerk weight cut, i.i.d. noise of
# std 0.6 costs about 0.006 per step against 0.11 of progress at cruise). Half a gradient step per
# env step (train_freq 16, gradient_steps 8) buys twice the env steps on 2 cores.

mix:
  n_timesteps: 100000
  n_envs: 1
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
  env_kwargs: {reward: {harsh_accel: 0.005}}
  learning_rate: 3.0e-4
  buffer_size: 100000
  learning_starts: 5000
  batch_size: 256
  tau: 0.01
  gamma: 0.99
  train_freq: 16
  gradient_steps: 8
  ent_coef: auto
  policy_kwargs: {net_arch: [64, 64]}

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
