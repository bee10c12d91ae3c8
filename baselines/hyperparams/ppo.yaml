# PPO hyperparameters, rl-baselines3-zoo style: one entry per env id (or the mix name), with
# `default` for any GreenSpray id not listed. Every key other than n_timesteps, n_envs, policy and
# normalize goes to stable_baselines3.PPO. policy_kwargs.activation_fn names a torch.nn class.
# Budgets fit the 2-core CPU of the first session (see baselines/models/*.json for what was run).
# Exploration: with i.i.d. Gaussian noise (log_std_init -0.5, no gSDE) the jerk and steer-rate
# penalties that the noise itself causes outweigh the progress reward, and a first 97k-step run on
# the mix learned to stand still (0/16 held-out successes at every evaluation); gSDE (Raffin et
# al. 2021) explores with noise that stays smooth over time.

mix:  # every registered scenario, one drawn per episode (baselines.wrappers.ScenarioMixEnv)
  n_timesteps: 250000
  n_envs: 2
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  n_steps: 1024          # per env: 2048 steps per update
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  use_sde: true          # state-dependent exploration: smooth, so the jerk and steer-rate terms do
  sde_sample_freq: 16    # not punish the noise itself (1.6 s per noise draw)
  policy_kwargs: {net_arch: {pi: [64, 64], vf: [64, 64]}, activation_fn: Tanh, log_std_init: -2.0, ortho_init: false}

GreenSpray/Greenhouse-v0:  # the plain task: the default route, no actors
  n_timesteps: 200000
  n_envs: 2
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  use_sde: true          # state-dependent exploration: smooth, so the jerk and steer-rate terms do
  sde_sample_freq: 16    # not punish the noise itself (1.6 s per noise draw)
  policy_kwargs: {net_arch: {pi: [64, 64], vf: [64, 64]}, activation_fn: Tanh, log_std_init: -2.0, ortho_init: false}

default:  # any single scenario id
  n_timesteps: 200000
  n_envs: 2
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  use_sde: true          # state-dependent exploration: smooth, so the jerk and steer-rate terms do
  sde_sample_freq: 16    # not punish the noise itself (1.6 s per noise draw)
  policy_kwargs: {net_arch: {pi: [64, 64], vf: [64, 64]}, activation_fn: Tanh, log_std_init: -2.0, ortho_init: false}
