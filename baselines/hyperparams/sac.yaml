# SAC hyperparameters, rl-baselines3-zoo style: one entry per env id (or the mix name), with
# `default` for any GreenSpray id not listed. Every key other than n_timesteps, n_envs, policy and
# normalize goes to stable_baselines3.SAC. Observations are normalised (running mean and variance,
# saved with the model); rewards are not (off-policy targets would drift with the statistics).
# Small networks keep the shipped zip (actor, two critics, their targets and optimisers) a few
# hundred KB and the gradient steps affordable on a 2-core CPU.
#
# The `mix` entry is the issue-16 recipe (third session): the env options of ppo.yaml's mix (see
# the reasons there); the second session's recipe (the shipped models) is
# baselines/hyperparams/legacy/sac.yaml. 8 envs in one process; one gradient step per 4 env steps
# (train_freq 2 vectorised steps = 16 env steps, then 4 gradient steps) keeps the learner's share
# of 2 cores near the envs'.

mix:
  n_timesteps: 500000
  n_envs: 8
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
  env_kwargs:
    action_mode: speed
    observation: {blocks: [lookahead, objects, prev_action, cruise]}
    reward_mode: criteria
    reward: {stall_truncate_s: 10.0}
    info_level: minimal
    balance: steps
    random_start: {route: 0.5, coverage: 0.5}
  learning_rate: 3.0e-4
  buffer_size: 500000
  learning_starts: 10000
  batch_size: 256
  tau: 0.01
  gamma: 0.99
  train_freq: 2
  gradient_steps: 4
  ent_coef: auto
  policy_kwargs: {net_arch: [128, 128], optimizer_kwargs: {fused: true}}  # fused Adam: see ppo.yaml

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
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3.0, optimizer_kwargs: {fused: true}}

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
  policy_kwargs: {net_arch: [64, 64], log_std_init: -3.0, optimizer_kwargs: {fused: true}}
