"""An SB3 ``VecEnv`` over the native vector env (``greenspray_env.vector.GreenhouseVectorEnv``).

``train.py --vec-env native`` trains on it: all ``n_envs`` carts in this process, stepped together
by the compiled kernels, with what ``DummyVecEnv`` of ``Monitor``-wrapped envs gives SB3: ``dones``
that reset the sub-env in the same step, ``terminal_observation`` and ``TimeLimit.truncated`` in
the ended sub-env's info (with ``is_success``, and ``scenario_id`` on the mix), seeds ``seed + i``
at the next reset after :meth:`seed`. Each sub-env's trajectory is the one ``DummyVecEnv`` gives
(``tests/baselines/test_native_vec_env.py``). Episode statistics and the monitor file come from
:class:`EnvIndexVecMonitor` around it (:func:`baselines.training.make_vec_env` adds it): SB3's
``VecMonitor``, whose one file holds the episodes of all the envs, saying so.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import ResultsWriter
from stable_baselines3.common.vec_env import VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from greenspray_env.vector import GreenhouseVectorEnv


class NativeVecEnv(VecEnv):
    """``n_envs`` sub-envs made by ``env_fn`` (e.g. ``lambda: baselines.wrappers.make_env("mix")``),
    stepped by one :class:`GreenhouseVectorEnv` in same-step autoreset mode."""

    def __init__(self, env_fn: Callable[[], gym.Env], n_envs: int) -> None:
        self.venv = GreenhouseVectorEnv(n_envs, env_fn=env_fn, autoreset_mode="same_step")
        space = self.venv.single_action_space
        if not (isinstance(space, gym.spaces.Box) and space.shape == (2,)):  # (else it fails at the first step)
            made = self.venv.envs[0]
            what = made.spec.id if made.spec is not None else type(made.unwrapped).__name__
            self.venv.close()
            raise ValueError(
                f"NativeVecEnv steps GreenSpray envs (the greenhouse, the scenario mix: a Box action of 2 values); "
                f"env_fn made {what} with action space {space}: use stable_baselines3's DummyVecEnv for it"
            )
        super().__init__(n_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._actions: np.ndarray | None = None

    @property
    def envs(self) -> list[gym.Env]:
        return self.venv.envs

    def reset(self):
        opts = [dict(o) if o else None for o in self._options]
        if any(o != opts[0] for o in opts):
            raise ValueError("NativeVecEnv resets every sub-env with the same options; got different ones per env")
        obs, _ = self.venv.reset(seed=list(self._seeds), options=opts[0])
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rewards, term, trunc, info = self.venv.step(self._actions)
        dones = term | trunc
        infos: list[dict[str, Any]] = [{"TimeLimit.truncated": False} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            d = infos[i]
            d["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            d["terminal_observation"] = info["final_obs"][i]
            d.update(self.venv.final_infos[i])  # (the per-env dict of info["final_info"])
        self.rewards_f64 = rewards  # the env's own rewards, for EnvIndexVecMonitor's sums (SB3 gets float32)
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # ------------------------------------------------------------------ per-env access
    def _targets(self, indices: VecEnvIndices) -> list[gym.Env]:
        return [self.venv.envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [e.get_wrapper_attr(attr_name) if isinstance(e, gym.Wrapper) else getattr(e, attr_name)
                for e in self._targets(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for e in self._targets(indices):
            if isinstance(e, gym.Wrapper):
                e.set_wrapper_attr(attr_name, value)
            else:
                setattr(e, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        out = []
        for e in self._targets(indices):
            f = e.get_wrapper_attr(method_name) if isinstance(e, gym.Wrapper) else getattr(e, method_name)
            out.append(f(*method_args, **method_kwargs))
        return out

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        from stable_baselines3.common import env_util

        return [env_util.is_wrapped(e, wrapper_class) for e in self._targets(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [e.render() for e in self.venv.envs]


class EnvIndexVecMonitor(VecMonitor):
    """SB3's ``VecMonitor`` whose file says what it holds: one file for the episodes of all
    ``num_envs`` envs, in the order they ended (interleaved), so its header carries ``n_envs`` and
    every row an ``env`` column (the index of the env whose episode it is).

    With both, the run step an episode ended at is exact: env ``i``'s episodes follow each other from
    the session's start, so the running sum ``L`` of ``l`` over env ``i``'s rows is the number of
    vector steps taken when it ended, the run's step ``start + num_envs * L``
    (:func:`baselines.sessions.episode_end_steps`). A plain ``VecMonitor`` file tells neither: the
    sum of ``l`` over its rows counts the steps of finished episodes only, not the ones in progress.
    An episode's return ``r`` is ``Monitor``'s (what a DummyVecEnv run writes): the env's float64
    rewards summed in step order and rounded to 6 decimals (SB3's ``VecMonitor`` sums the float32
    rewards it is handed in float32: 1e-6-size differences). The rest (the ``episode`` info, the
    columns ``r, l, t`` and ``info_keywords``) is SB3's.
    """

    def __init__(self, venv: VecEnv, filename: str | None = None, info_keywords: tuple[str, ...] = ()) -> None:
        super().__init__(venv, None, info_keywords)  # (the file is ours: SB3's writer has no room for these)
        self._writer: ResultsWriter | None = None
        if filename:
            spec = getattr(venv, "spec", None)
            header = {"t_start": self.t_start, "env_id": str(spec.id if spec is not None else None),
                      "n_envs": int(self.num_envs)}  # fmt: skip
            self._writer = ResultsWriter(filename, header=header, extra_keys=(*info_keywords, "env"))
        self.episode_returns = np.zeros(self.num_envs)  # float64: Monitor's sums

    def reset(self) -> VecEnvObs:
        obs = super().reset()
        self.episode_returns = np.zeros(self.num_envs)
        return obs

    def step_wait(self) -> VecEnvStepReturn:
        """SB3's ``VecMonitor.step_wait`` but for the sums (Monitor's) and the ``env`` column."""
        obs, rewards, dones, infos = self.venv.step_wait()
        self.episode_returns += getattr(self.venv, "rewards_f64", rewards)
        self.episode_lengths += 1
        new_infos = list(infos)
        for i in np.flatnonzero(dones):  # (the order VecMonitor's rows take: by step, then env)
            info = dict(infos[i])
            episode = {"r": round(float(self.episode_returns[i]), 6), "l": int(self.episode_lengths[i]),
                       "t": round(time.time() - self.t_start, 6)}
            for key in self.info_keywords:
                episode[key] = info[key]
            info["episode"] = episode
            self.episode_count += 1
            self.episode_returns[i] = 0.0
            self.episode_lengths[i] = 0
            if self._writer is not None:
                self._writer.write_row({**episode, "env": int(i)})
            new_infos[i] = info
        return obs, rewards, dones, new_infos

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
        super().close()
