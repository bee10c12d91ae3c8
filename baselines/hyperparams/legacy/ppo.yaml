# PPO hyperparameters, rl-baselines3-zoo style: one entry per env id (or the mix name), with
# `default` for any GreenSpray id not listed. Every key other than n_timesteps, n_envs, policy and
# normalize goes to stable_baselines3.PPO. policy_kwargs.activation_fn names a torch.nn class.
# Budgets fit the 2-core CPU of the first session (see baselines/models/*.json for what was run).
# Exploration: with i.i.d. Gaussian noise (log_std_init -0.5, no gSDE) the jerk and steer-rate
# penalties that the noise itself causes outweigh the progress reward, and a first 97k-step run on
# the mix learned to stand still (0/16 held-out successes at every evaluation); gSDE (Raffin et
# al. 2021) explores with noise that stays smooth over time.
#
# Second session (the `mix` entry): the first recipe never reached a goal; diagnosis in
# baselines/models/README.md. Two changes, both measured:
# - env_kwargs.reward.harsh_accel 0.05 -> 0.005 (the env's default was 0.05 when these ran and is
#   0.005 since; kept here so the recipe reads the same at either default; `env_kwargs` go to
#   every training and evaluation env, rl-zoo style). With 0.05 the stack's own drive scores
#   -26 on leader-agv (-56 from the jerk term alone) against +6 for creeping at 0.2 m/s and -8 for
#   a collision, so braking for an actor and resuming was the worst thing a policy could learn.
# - updates 10x smaller: the first run's approx_kl was 0.05-0.57 per update (clip fraction
#   0.35-0.52) and its evaluation collapsed to a contact in every scenario at 125k steps;
#   learning_rate 1e-4 and target_kl 0.02 (early stop of the epochs) keep each update near the
#   clip range. gamma 0.995 (a 20 s horizon): the goal lies 10-40 s ahead in the actor scenarios.
# - squash_output (tanh on the gSDE action, as SAC does): without it a 300k-step run learned an
#   accelerator mean of 1.5-1.8 (clipped to 1) on forward-braking and leader-agv; every sample of
#   the exploration noise was then clipped to the same full throttle, so the rollouts could not show
#   that braking pays, and the cart hit the AGV at 1.5 m/s in every evaluation.

mix:  # every registered scenario, one drawn per episode (baselines.wrappers.ScenarioMixEnv)
  n_timesteps: 250000
  n_envs: 2
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  env_kwargs: {reward: {harsh_accel: 0.005}}
  n_steps: 1024          # per env: 2048 steps per update
  batch_size: 256
  n_epochs: 10
  learning_rate: 1.0e-4
  target_kl: 0.02
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  use_sde: true          # state-dependent exploration: smooth, so the jerk and steer-rate terms do
  sde_sample_freq: 16    # not punish the noise itself (1.6 s per noise draw)
  policy_kwargs: {net_arch: {pi: [64, 64], vf: [64, 64]}, activation_fn: Tanh, log_std_init: -2.0, ortho_init: false,
                  squash_output: true}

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
