"""An SB3 ``VecEnv`` over the native vector env (``greenspray_env.vector.GreenhouseVectorEnv``).

``train.py --vec-env native`` trains on it: all ``n_envs`` carts in this process, stepped together
by the compiled kernels, with what ``DummyVecEnv`` of ``Monitor``-wrapped envs gives SB3: ``dones``
that reset the sub-env in the same step, ``terminal_observation`` and ``TimeLimit.truncated`` in
the ended sub-env's info, seeds ``seed + i`` at the next reset after :meth:`seed`, per-env reset
options, each env's own ``reset_infos``. Each sub-env's trajectory is the one ``DummyVecEnv`` gives
(``tests/baselines/test_native_vec_env.py``).

Infos: every step's info of every env is the single env's (its ``info_level``, which should be the
adapter's: see :class:`NativeVecEnv`), key for key and value for value, with DummyVecEnv's
``TimeLimit.truncated`` (and ``terminal_observation`` at an episode's end): ``time_s``,
``is_success``, ``cost`` (for safe-RL code), ``contact`` (the episode's first contact as
``{"kind", "name", "time_s"}``, ``{}`` before one), on the mix ``scenario_id``, ``stalled`` where
the criteria reward's stall clock ended the episode; with ``info_level="full"`` also ``cart``,
``perception``, ``route``, ``safety`` and ``reward_terms``. One exception, for speed: at
``info_level="minimal"`` the kernels do not build the step's ``reward_terms`` (that is the full
info's work: about twice the env's step time at 32 envs), so the adapter's minimal infos lack the
single env's ``reward_terms``; pass ``info_level="full"`` for them
(``tests/baselines/test_native_vec_env.py::test_infos_are_dummy_vec_envs_at_each_info_level``).
``set_attr`` and ``env_method`` reach the kernels (the vector env takes the configs again). Episode
statistics and the monitor file come from :class:`EnvIndexVecMonitor` around it
(:func:`baselines.training.make_vec_env` adds it): SB3's ``VecMonitor``, whose one file holds the
episodes of all the envs, saying so, its header's ``env_id`` the sub-envs' (what each ``Monitor``
file of a DummyVecEnv run says).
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

from greenspray_env.vector import GreenhouseVectorEnv, _mix_of


class NativeVecEnv(VecEnv):
    """``n_envs`` sub-envs made by ``env_fn`` (e.g. ``lambda: baselines.wrappers.make_env("mix")``),
    stepped by one :class:`GreenhouseVectorEnv` in same-step autoreset mode.

    ``env_fn`` may also be a list of env factories, one per sub-env (then ``n_envs`` is its length),
    as ``stable_baselines3.common.env_util.make_vec_env(..., vec_env_cls=NativeVecEnv)`` passes them;
    they must make the same kind of env (the same spaces). SB3's ``make_vec_env`` puts each env in a
    ``Monitor``, whose ``step()`` the kernels cannot see through: every sub-env then runs its own
    ``step()`` (the same trajectories and infos as DummyVecEnv, ``episode`` included, but none of the
    kernels' speed); ``baselines.training.make_vec_env(..., "native")`` is the fast way.

    ``info_level``: the vector env's, ``"minimal"`` or ``"full"``; each step's infos are then what
    DummyVecEnv gives of envs made with that ``info_level`` (the module's doc; at ``"minimal"`` without
    ``reward_terms``). The infos hold the keys of the adapter's level whatever the sub-envs' own
    ``info_level`` (a sub-env stepped by its own ``step()`` gives its own info). ``reset_infos`` are
    the sub-envs' own reset infos, at any level. :meth:`set_options` takes one dict for all or one per env: a
    reset resets each run of consecutive envs with equal options together.
    """

    def __init__(self, env_fn: Callable[[], gym.Env] | Sequence[Callable[[], gym.Env]], n_envs: int | None = None,
                 info_level: str = "minimal") -> None:
        if not callable(env_fn):
            fns = list(env_fn)
            if not fns or not all(callable(f) for f in fns):
                raise TypeError("NativeVecEnv takes an env factory and n_envs, or a non-empty list of env factories")
            if n_envs is not None and n_envs != len(fns):
                raise ValueError(f"NativeVecEnv got {len(fns)} env factories and n_envs={n_envs}")
            n_envs = len(fns)
            made = iter(fns)

            def env_fn() -> gym.Env:  # the vector env calls it once per sub-env, in order
                return next(made)()

        elif n_envs is None:
            raise TypeError("NativeVecEnv(env_fn, n_envs): give the number of envs (or a list of env factories)")
        self.venv = GreenhouseVectorEnv(n_envs, env_fn=env_fn, autoreset_mode="same_step", info_level=info_level)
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
        self._closed = False
        self._mixes = [_mix_of(e) for e in self.venv.envs]  # the training mix of each sub-env (or None)

    @property
    def spec(self):
        """The sub-envs' spec (sub-env 0's), as ``Monitor`` reads it for its file's ``env_id``."""
        return self.venv.envs[0].spec

    @property
    def envs(self) -> list[gym.Env]:
        return self.venv.envs

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("this NativeVecEnv is closed: make a new one")

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        """SB3's: one dict of options for every env, or a list of one per env (None or {} for none);
        refused here, the options before kept, where a reset could not take them."""
        before = self._options
        super().set_options(options)
        opts = self._options
        why = None
        if len(opts) != self.num_envs:
            why = f"got {len(opts)} options for {self.num_envs} envs"
        elif any(o is not None and not isinstance(o, dict) for o in opts):
            why = "each env's options are a dict (or None)"
        elif any(o and "reset_mask" in o for o in opts):
            why = "options['reset_mask'] is the vector env's; NativeVecEnv.reset resets every env"
        if why is not None:
            self._options = before
            raise ValueError(f"set_options: {why}")

    def reset(self):
        self._check_open()
        n = self.num_envs
        opts = [dict(o) if o else None for o in self._options]
        seeds = list(self._seeds)
        start = 0
        while start < n:  # each run of consecutive envs with equal options together (one run: all at once)
            stop = start + 1
            while stop < n and _same(opts[stop], opts[start]):
                stop += 1
            if start == 0 and stop == n:
                obs, _ = self.venv.reset(seed=seeds, options=opts[0])
            else:
                mask = np.zeros(n, dtype=bool)
                mask[start:stop] = True
                obs, _ = self.venv.reset(seed=seeds, options={**(opts[start] or {}), "reset_mask": mask})
            start = stop
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = list(self.venv.reset_infos)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._check_open()
        self._actions = np.asarray(actions)

    def step_wait(self):
        self._check_open()
        venv = self.venv
        obs, rewards, term, trunc, info = venv.step(self._actions)
        dones = term | trunc
        success, cost = info["is_success"].tolist(), info["cost"].tolist()
        own = venv._step_infos  # a sub-env's whole step info: full info, or one stepped by its own step()
        cores, mixes = venv._cores, self._mixes
        infos: list[dict[str, Any]] = []
        for i in range(self.num_envs):  # (the single env's info: GreenhouseEnv.step, the mix's scenario_id)
            if dones[i]:
                d = dict(venv.final_infos[i])  # (the per-env dict of info["final_info"]): the flags, the full info
                if isinstance(own.get(i, {}).get("contact"), dict):  # (its own step(): the flag replaced its dict)
                    d["contact"] = own[i]["contact"]
                contact, time_s = venv.final_contacts[i] or (None, None)
                self.reset_infos[i] = venv.reset_infos[i]  # the next episode's, as DummyVecEnv's
            else:
                d = dict(own[i]) if i in own else {}
                d.setdefault("is_success", success[i])
                d.setdefault("cost", cost[i])
                core = cores[i]
                contact, time_s = (core._contact, core.world.time_s) if core is not None else (None, None)
                if mixes[i] is not None:
                    d["scenario_id"] = mixes[i].env_ids[mixes[i].current]
            detail = d.pop("contact_detail", contact)  # (the vector env's full info: the contact's dict)
            if not isinstance(d.get("contact"), dict):  # (the vector env's flag: whether there was one)
                d["contact"] = {} if detail is None else dict(detail)
            if "time_s" not in d and time_s is not None:
                d["time_s"] = time_s
            d["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            if dones[i]:
                d["terminal_observation"] = info["final_obs"][i]
            infos.append(d)
        self.rewards_f64 = rewards  # the env's own rewards, for EnvIndexVecMonitor's sums (SB3 gets float32)
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self._closed = True
        self.venv.close()

    # ------------------------------------------------------------------ per-env access
    def _targets(self, indices: VecEnvIndices) -> list[gym.Env]:
        return [self.venv.envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [e.get_wrapper_attr(attr_name) if isinstance(e, gym.Wrapper) else getattr(e, attr_name)
                for e in self._targets(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set on the envs ``indices``, all or none (``GreenhouseVectorEnv.set_attr``'s check): a value a
        sub-env refuses (``GreenhouseEnv.check_configs``: e.g. a cart's length mid-episode) is kept by
        none of them, the error raised; then the vector env's kernels take their configs again, so e.g.
        a new ``cart_config`` applies from the next step."""
        self.venv._set_all_or_none(attr_name, {i: value for i in self._get_indices(indices)})

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call on the envs ``indices``; then, as :meth:`set_attr`, the kernels take the configs again."""
        out = []
        try:
            for e in self._targets(indices):
                f = e.get_wrapper_attr(method_name) if isinstance(e, gym.Wrapper) else getattr(e, method_name)
                out.append(f(*method_args, **method_kwargs))
        finally:
            self.venv._refresh()
        return out

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        from stable_baselines3.common import env_util

        return [env_util.is_wrapped(e, wrapper_class) for e in self._targets(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [e.render() for e in self.venv.envs]


def _same(a: dict | None, b: dict | None) -> bool:
    """Whether two envs' reset options are equal (options that cannot be compared count as different)."""
    try:
        return bool(a == b)
    except (ValueError, TypeError):  # e.g. numpy arrays among them
        return a is b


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
