# Ray Tune search spaces for PPO (train.py --backend ray --tune N), rl-zoo style: one entry per env
# id (or the mix name), `default` for any other. Each hyperparameter maps to one distribution:
# {loguniform: [low, high]}, {uniform: [low, high]}, {quniform: [low, high, q]},
# {randint: [low, high]} (high excluded) or {choice: [a, b, ...]}. A sample overrides the env's
# entry in ppo.yaml; the rest of that entry is kept. See baselines/ray_training.py.

mix:
  learning_rate: {loguniform: [3.0e-5, 1.0e-3]}
  n_steps: {choice: [256, 512, 1024]}     # per env (n_envs 2): multiples of batch_size 256
  gamma: {uniform: [0.98, 0.999]}

default:
  learning_rate: {loguniform: [3.0e-5, 1.0e-3]}
  n_steps: {choice: [256, 512, 1024]}
  gamma: {uniform: [0.98, 0.999]}
