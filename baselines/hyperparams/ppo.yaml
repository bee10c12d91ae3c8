# PPO hyperparameters, rl-baselines3-zoo style: one entry per env id (or the mix name), with
# `default` for any GreenSpray id not listed. Every key other than n_timesteps, n_envs, policy and
# normalize goes to stable_baselines3.PPO. policy_kwargs.activation_fn names a torch.nn class.
# Budgets fit the 2-core CPU of the first session (see baselines/models/*.json for what was run).
# Exploration: with i.i.d. Gaussian noise (log_std_init -0.5, no gSDE) the jerk and steer-rate
# penalties that the noise itself causes outweigh the progress reward, and a first 97k-step run on
# the mix learned to stand still (0/16 held-out successes at every evaluation); gSDE (Raffin et
# al. 2021) explores with noise that stays smooth over time.
#
# The `mix` entry is the issue-16 recipe (third session); the recipe the shipped models were trained
# with (second session) is baselines/hyperparams/legacy/ppo.yaml, whose comments give the reasons for
# the choices kept here (normalisation, small updates with target_kl). What changed and why
# (baselines/models/README.md has the measurements behind each):
# - action_mode speed: action 0 is a speed setpoint, so zero-mean exploration noise dithers around
#   0.75 m/s instead of braking on average (in accel mode uniform random actions averaged 0.03 m/s);
#   plain Gaussian noise (no gSDE, no squash): the setpoint and the steering actuator's rate limit
#   smooth it, and the harsh terms are small;
# - observation blocks: route look-ahead points in the cart's frame, the 4 nearest perceived objects
#   with relative velocity, the previous action, the cruise speed (what the stack is given);
# - reward_mode criteria: progress up to cruise only, the gap-dependent speed limit, a bounded
#   tracking bonus, contact -50, and truncation after 10 s standing with the way clear;
# - the mix balanced by steps, route and coverage episodes starting at a random point of the
#   route half of the time (their headland turns come late otherwise);
# - 8 envs in one process (the native vector env; `auto` picks subprocesses only where the cores allow),
#   minimal step info: 3.5x the env steps per second of 2 subprocesses on 2 cores.
# - Adam with fused=True (every entry; eps 1e-5 as SB3 sets for PPO when no optimizer_kwargs are
#   given): one kernel per step over all the parameters instead of about ten tensor operations per
#   parameter, the same update up to rounding (4e-8 on a test net); 3-5 % more training steps/s on
#   the mix (benchmarks/training_throughput.py --native-only, README).

mix:  # every registered scenario (baselines.wrappers.ScenarioMixEnv)
  n_timesteps: 2000000
  n_envs: 8
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  env_kwargs:
    action_mode: speed
    observation: {blocks: [lookahead, objects, prev_action, cruise]}
    reward_mode: criteria
    reward: {stall_truncate_s: 10.0}
    info_level: minimal
    balance: steps
    random_start: {route: 0.5, coverage: 0.5}
  n_steps: 256           # per env: 2048 steps per update
  batch_size: 256
  n_epochs: 10
  learning_rate: 2.0e-4
  target_kl: 0.03
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: {pi: [128, 128], vf: [128, 128]}
    activation_fn: Tanh
    log_std_init: -1.0
    optimizer_kwargs: {eps: 1.0e-5, fused: true}  # SB3's eps for PPO; fused: see the top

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
  policy_kwargs: {net_arch: {pi: [64, 64], vf: [64, 64]}, activation_fn: Tanh, log_std_init: -2.0, ortho_init: false,
                  optimizer_kwargs: {eps: 1.0e-5, fused: true}}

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
  policy_kwargs: {net_arch: {pi: [64, 64], vf: [64, 64]}, activation_fn: Tanh, log_std_init: -2.0, ortho_init: false,
                  optimizer_kwargs: {eps: 1.0e-5, fused: true}}
