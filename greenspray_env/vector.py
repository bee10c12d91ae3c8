"""The native vector env: N carts in one process, the heavy work of a step batched across them.

``gymnasium.make_vec("GreenSpray/<Id>-v0", num_envs=N, vectorization_mode="vector_entry_point")``
returns a :class:`GreenhouseVectorEnv`. Each sub-env is the single env itself (a
:class:`~greenspray_env.env.GreenhouseEnv`, or the env a factory makes, e.g. the training mix),
with its own generator, episode source and pymunk space, so resets are the single env's own; a
step of all N is

1. the actors' scripts of each sub-env (Python, ``World.advance_actors``);
2. one compiled call for the cart's substeps of every sub-env, with, for each, whether a contact
   can begin in the step (``vector_kernels.substeps_batch``): where it cannot, the pose is
   pymunk's integration repeated exactly and pymunk is not called; where it can, pymunk steps
   the sub-env's space as the single env does (``World.run_substeps``), so contacts are exact;
3. one compiled call for the lidar, the route projection, the gaps, the observation and the
   reward of every sub-env (``vector_kernels.observe_batch``), and, where the env has observation
   blocks (observation.py), three for the blocks of every sub-env (``vector_kernels.perceived_batch``,
   ``lookahead_batch``, ``blocks_batch``), and one for the criteria reward (reward.py;
   ``vector_kernels.criteria_batch``).

A coasted step (no pymunk) leaves the cart's pymunk body where it was: the cart's pose is its
``x``, ``y``, ``heading``, and ``World.coast`` hands it to pymunk at the sub-env's next pymunk step.

Every sub-env's trajectory (observations, rewards, terminations, truncations) is the single env's
with the same seed, bit for bit; ``tests/env/test_vector.py`` checks it on every registered id.
A sub-env whose env is not the plain ``GreenhouseEnv`` behind ``TimeLimit``, ``OrderEnforcing``,
``PassiveEnvChecker`` and wrappers that leave ``step()`` alone (or the scenario mix's choice of
one) is stepped by its own ``step()`` instead, so it stays right, only slower.

Autoreset: Gymnasium 1.x's ``AutoresetMode.NEXT_STEP`` by default (``metadata["autoreset_mode"]``):
the step after a sub-env's episode ends resets it, returns its first observation with reward 0
and ignores its action (which may then be anything, NaN included). ``autoreset_mode="same_step"``
resets it in the step that ends the episode, with Gymnasium's ``SyncVectorEnv`` layout: the last
observation in ``info["final_obs"]`` (an object array, one entry per sub-env) and the last step's
info in ``info["final_info"]``, a dict of batched arrays each with its ``_key`` mask, both with the
``_final_obs`` / ``_final_info`` masks of the sub-envs that ended (so
``info["final_info"]["is_success"][info["_final_info"]]``). It holds ``is_success``, ``cost``,
``contact`` (bool, as in ``info``), ``stalled`` where the criteria reward's stall clock ran out
and, on the training mix, ``scenario_id``; with ``info_level="full"`` (or for a sub-env stepped by
its own ``step()``) the last step's whole info besides, and with ``"full"`` the new episode's reset
info is in ``info``, as Gymnasium's same-step autoreset gives them. The same final info, one dict
per sub-env (None where the episode did not end), is in the attribute ``final_infos``, and each
sub-env's latest reset info in ``reset_infos`` (at any info level): what SB3's ``VecEnv`` expects
(the adapter ``baselines.native_vec_env.NativeVecEnv`` reads them).

``info``: ``info_level="minimal"`` (default) gives batched arrays ``is_success``, ``cost`` and
``contact`` (bool: the episode has had a contact, as the single env's ``info["contact"]`` is not
empty); ``"full"`` adds the single env's per-step fields as batched arrays:
``time_s``, ``cart``, ``route``, ``safety`` and ``reward_terms`` as dicts of arrays, ``perception``
and ``contact_detail`` as object arrays (each key with Gymnasium's ``_key`` mask).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from greenspray_env import vector_kernels as K
from greenspray_env.actors import update_actor_table
from greenspray_env.env import GreenhouseEnv, RewardConfig, sum_terms
from greenspray_env.sensors import perceive

_PASSIVE_WRAPPERS = (gym.wrappers.OrderEnforcing, gym.wrappers.PassiveEnvChecker)
_AUTORESET = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}


def _core(env: gym.Env) -> tuple[GreenhouseEnv | None, int | None, list[Callable[[], None]]]:
    """The ``GreenhouseEnv`` a sub-env steps this episode, its time limit and what must hear of each
    step; ``(None, None, [])`` when something between them would change a step (then the sub-env's
    own ``step()`` runs). An env that hands its steps to an env ``active`` and counts them with
    ``count_step()`` (the training mix, ``baselines.wrappers.ScenarioMixEnv``) is seen through."""
    limit = None
    counters: list[Callable[[], None]] = []
    e = env
    while True:
        if type(e) is GreenhouseEnv:
            return e, limit, counters
        if isinstance(e, gym.wrappers.TimeLimit):
            limit = e._max_episode_steps if limit is None else min(limit, e._max_episode_steps)
            e = e.env
        elif isinstance(e, _PASSIVE_WRAPPERS) or (isinstance(e, gym.Wrapper) and type(e).step is gym.Wrapper.step):
            e = e.env  # a wrapper that leaves step() alone (e.g. one that only chooses resets)
        elif hasattr(e, "active") and callable(getattr(e, "count_step", None)):
            counters.append(e.count_step)  # the training mix: one scenario env per episode, steps counted
            e = e.active
        else:
            return None, None, []


def _fast_ok(core: GreenhouseEnv) -> bool:
    """Whether the kernels may step this env (rendering to a window is left to its own step)."""
    return core.render_mode != "human" and core._n_base == core.sensor_config.n_beams + 10



def _mix_of(env):
    """The training mix (an env with ``env_ids`` and ``current``) at or inside ``env``'s wrappers, or
    None: Gymnasium 1.x wrappers do not forward attributes, and the held-out evaluation wraps the mix
    in its episode list."""
    while env is not None:
        if hasattr(env, "env_ids") and hasattr(env, "current"):
            return env
        env = getattr(env, "env", None)
    return None


def _perceived_rows(core: GreenhouseEnv, x: float, y: float) -> list[tuple]:
    """The sub-env's perceived objects (``sensors.perceive``'s test, in its order) as rows of the
    ``objects`` block's inputs, nearest first as ``ObservationBlocks.fill`` sorts them (by Python's
    ``math.hypot``, ties in perception order): (distance, dx, dy, vx, vy, length, width, is person,
    is AGV)."""
    c = core._cart
    ox, oy = core._lidar.mount(c.x, c.y, c.heading)
    reach = core.sensor_config.perception_range_m
    rows = []
    for a in core._actors:
        spec = a.spec
        if math.hypot(a.x - ox, a.y - oy) - spec.bounding_radius_m <= reach:
            dx, dy = a.x - x, a.y - y
            person = spec.kind == "person"
            rows.append((math.hypot(dx, dy), dx, dy, a.vx, a.vy,
                         2 * spec.radius_m if person else spec.length_m, 2 * spec.radius_m if person else spec.width_m,
                         1.0 if person else 0.0, 1.0 if spec.kind == "agv" else 0.0))
    rows.sort(key=lambda r: r[0])
    return rows


def check_render_mode(render_mode: str | None) -> None:
    """The vector env renders ``rgb_array`` frames (``render()`` returns one per sub-env); a window
    per sub-env (``human``) is refused."""
    if render_mode == "human":
        raise ValueError("the vector env renders 'rgb_array' frames only; render_mode='human' is not supported "
                         "(render_mode='rgb_array' gives a frame per sub-env from render())")


def _seeds(seed: Any, n: int) -> list[int | None]:
    """The sub-envs' seeds of ``reset(seed=...)``: None, an int (``seed + i`` for sub-env i) or one
    int (or None) per sub-env."""
    if seed is None:
        return [None] * n
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool | np.bool_):
        return _non_negative([int(seed) + i for i in range(n)])
    if isinstance(seed, str | bytes) or not isinstance(seed, Sequence | np.ndarray):
        raise TypeError(f"reset(seed=...) takes None, an int or a list of {n} ints (or None), got {seed!r:.80}")
    seeds = list(seed)
    bad = [v for v in seeds
           if v is not None and (isinstance(v, bool | np.bool_) or not isinstance(v, int | np.integer))]
    if bad:
        raise TypeError(f"reset(seed=[...]) holds {bad[0]!r:.40}: each sub-env's seed is an int or None")
    if len(seeds) != n:
        raise ValueError(f"reset(seed=...) got {len(seeds)} seeds for {n} sub-envs")
    return _non_negative([None if v is None else int(v) for v in seeds])


def _non_negative(seeds: list[int | None]) -> list[int | None]:
    """The seeds, or ``ValueError`` naming the first sub-env whose seed is negative (Gymnasium's own
    error names no sub-env)."""
    for i, v in enumerate(seeds):
        if v is not None and v < 0:
            raise ValueError(f"reset(seed=...): the seed of sub-env {i} is {v}; seeds must be >= 0")
    return seeds


def _reset_mask(mask: Any, n: int) -> np.ndarray:
    """``options["reset_mask"]``: which sub-envs to reset, booleans (or 0/1) of shape (n,); all when None."""
    if mask is None:
        return np.ones(n, dtype=bool)
    m = np.asarray(mask)
    if m.shape != (n,):
        raise ValueError(f"options['reset_mask'] must have shape ({n},), got {m.shape}")
    if m.dtype != bool and not (m.dtype.kind in "iu" and np.isin(m, (0, 1)).all()):
        raise ValueError(f"options['reset_mask'] must be booleans (or 0/1), one per sub-env, got {m.tolist()!r:.80}")
    return m.astype(bool)


_MISSING = object()


def _set(env: gym.Env, name: str, value: Any) -> None:
    if isinstance(env, gym.Wrapper):
        env.set_wrapper_attr(name, value)
    else:
        setattr(env, name, value)


#: info keys whose values are a dict, empty or None (``contact``, ``contact_detail``): batched as object arrays
_OBJECT_INFO_KEYS = frozenset({"contact", "contact_detail"})


class GreenhouseVectorEnv(VectorEnv):
    """``num_envs`` greenhouse carts stepped together (see the module docstring).

    ``env_fn``: a factory of one sub-env (default: ``GreenhouseEnv(**env_kwargs)``), put behind a
    ``TimeLimit`` of ``max_episode_steps`` when given; ``gymnasium.make_vec`` passes the id's
    keyword arguments and time limit. ``autoreset_mode``: ``"next_step"`` (default) or ``"same_step"``.
    ``info_level``: ``"minimal"`` or ``"full"``.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}

    def __init__(
        self,
        num_envs: int = 1,
        env_fn: Callable[[], gym.Env] | None = None,
        max_episode_steps: int | None = None,
        autoreset_mode: str | AutoresetMode = "next_step",
        info_level: str = "minimal",
        **env_kwargs: Any,
    ) -> None:
        if not (isinstance(num_envs, int | np.integer) and num_envs >= 1):
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        mode = _AUTORESET.get(autoreset_mode, autoreset_mode) if isinstance(autoreset_mode, str) else autoreset_mode
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be 'next_step' or 'same_step', got {autoreset_mode!r}")
        if info_level not in ("minimal", "full"):
            raise ValueError(f"info_level must be 'minimal' or 'full', got {info_level!r}")
        if env_fn is None:
            check_render_mode(env_kwargs.get("render_mode"))

            def env_fn() -> gym.Env:
                return GreenhouseEnv(**env_kwargs)

        elif env_kwargs:
            raise TypeError(f"pass env keyword arguments to env_fn, not beside it: {sorted(env_kwargs)}")
        self.num_envs = int(num_envs)
        self.envs = [env_fn() for _ in range(self.num_envs)]
        if max_episode_steps is not None:
            self.envs = [gym.wrappers.TimeLimit(e, int(max_episode_steps)) for e in self.envs]
        self.metadata = dict(self.metadata, autoreset_mode=mode)
        self.autoreset_mode = mode
        self.info_level = info_level
        self.render_mode = getattr(self.envs[0], "render_mode", None)
        if self.render_mode == "human":  # a factory's envs (the scenario and procedural ids)
            self.close_extras()
            check_render_mode(self.render_mode)
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        for i, e in enumerate(self.envs):
            if e.observation_space != self.single_observation_space or e.action_space != self.single_action_space:
                raise ValueError(f"sub-env {i} has other spaces than sub-env 0")
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        n = self.num_envs
        self._obs = np.zeros((n,) + self.single_observation_space.shape, dtype=np.float32)
        self._cores: list[GreenhouseEnv | None] = [None] * n
        self._limits: list[int | None] = [None] * n
        self._counters: list[list[Callable[[], None]]] = [[] for _ in range(n)]
        self._fast = np.zeros(n, dtype=bool)
        self._clear = np.full(n, -1.0)  # clearance at the start of the next step (-1: unknown, use pymunk)
        self._contact_code = np.full(n, -1, dtype=np.int64)
        self._ended = np.zeros(n, dtype=bool)
        self._has_reset = False
        self._dirty = True
        self._consts: dict[int, tuple] = {}
        #: sub-env steps so far: by the kernels with pymunk, by the kernels without it (no contact
        #: could begin), by the sub-env's own step()
        self.step_counts = {"pymunk": 0, "coasted": 0, "own_step": 0}
        self._stalled = np.zeros(n, dtype=bool)
        #: each sub-env's info from its latest reset (``reset()`` or an autoreset), as it returned it
        self.reset_infos: list[dict[str, Any]] = [{} for _ in range(n)]
        #: same-step autoreset: the final info of each sub-env whose episode ended in the last step, as
        #: one dict (what ``info["final_info"]`` batches; None for the others), for per-env readers
        #: (the SB3 adapter)
        self.final_infos: list[dict[str, Any] | None] = [None] * n
        #: same-step autoreset: each ended episode's first contact (``{"kind", "name", "time_s"}`` or None)
        #: and its clock at the end, read before the sub-env's reset (the single env's last ``contact`` and
        #: ``time_s``, which the minimal final info holds only as a flag), None for the others
        self.final_contacts: list[tuple[dict | None, float] | None] = [None] * n

    # ------------------------------------------------------------------ per-episode bookkeeping
    def _adopt(self, i: int) -> None:
        """After sub-env ``i`` reset: find what it steps this episode and whether the kernels may."""
        core, limit, counters = _core(self.envs[i])
        self._cores[i], self._limits[i], self._counters[i] = core, limit, counters
        self._fast[i] = core is not None and _fast_ok(core) and self._same_config(core)
        self._clear[i] = -1.0
        self._contact_code[i] = -1
        self._dirty = True

    def _same_config(self, core: GreenhouseEnv) -> bool:
        """Every fast sub-env must share the kernels' constants (the configs); a sub-env with other
        configs than the first fast one is stepped by its own ``step()``."""
        key = core._configs()
        if not self._consts:
            self._consts[0] = key
            self._set_constants(core)
            return True
        return self._consts[0] == key

    def _set_constants(self, core: GreenhouseEnv) -> None:
        cfg, sen, saf = core.cart_config, core.sensor_config, core.safety_config
        rc, sim = core.reward_config, core.sim_config
        self._angles = np.ascontiguousarray(core._lidar._angles if hasattr(core, "_lidar") else sen.beam_angles())
        self._params = np.array(
            [
                sen.max_range_m, sen.mount_x_m, cfg.rear_overhang_m, cfg.front_from_rear_axle_m, 0.5 * cfg.width_m,
                cfg.max_speed_mps, cfg.max_steer_rad, cfg.emergency_brake_mps2, sim.cross_track_scale_m,
                cfg.min_turn_radius_m, saf.static_search_m, saf.prediction_horizon_s, saf.cost_gap_m,
                saf.standstill_mps, saf.safety_distance_m, sim.dt_control_s, sim.goal_tolerance_m,
                sen.range_noise_std_m, cfg.max_steer_rate_radps, K.CLEARANCE_CAP_M, *core._k_lookahead,
                1.0 if sen.fov_deg >= 360.0 else 0.0,
            ],
            dtype=float,
        )
        names = ("progress_per_m", "goal", "contact", "safety_zone", "violation", "lateral_per_m2", "harsh_accel",
                 "harsh_steer", "time")  # RewardConfig's (a criteria reward is the env's own, in Python)
        self._reward_w = np.array([getattr(rc, k, 0.0) if isinstance(rc, RewardConfig) else 0.0 for k in names])
        self._cart_consts = (
            cfg.wheelbase_m, cfg.max_steer_rad, cfg.max_steer_rate_radps, cfg.max_accel_mps2,
            cfg.emergency_brake_mps2, cfg.max_speed_mps,
            math.hypot(cfg.front_from_rear_axle_m, 0.5 * cfg.width_m) + 1e-9,
        )
        self._noisy = sen.range_noise_std_m > 0
        self._perception_m = float(sen.perception_range_m)
        self._noise_std = sen.range_noise_std_m

    def _rebuild(self) -> None:
        """Concatenate every fast sub-env's route, static geometry and actor table (after resets);
        each world's actor table becomes a view into the concatenation, so its in-place updates
        land where the kernels read them."""
        n = self.num_envs
        xy, hd, ss, kk, ds = [], [], [], [], np.ones(n)
        segs, groups, boxes, walls, acts, bound = [], [], [], [], [], []
        ro, so, bo, wo, ao = ([0] for _ in range(5))
        for i in range(n):
            core = self._cores[i]
            if self._fast[i]:
                r = core._route
                xy.append(r.xy), hd.append(r.heading_rad), ss.append(r.s_m), kk.append(r.curvature_per_m)
                ds[i] = r._ds
                g = core.world.geometry
                segs.append(g.segments)
                groups.append(core._monitor._groups)
                boxes.append(g.boxes)
                walls.append(g.wall_rows)
                acts.append(core.world.actor_table)
                bound += [a.spec.bounding_radius_m for a in core.world.actors]
                ro.append(ro[-1] + len(r.s_m)), so.append(so[-1] + len(g.segments)), bo.append(bo[-1] + len(g.boxes))
                wo.append(wo[-1] + len(walls[-1])), ao.append(ao[-1] + len(acts[-1]))
            else:
                for off in (ro, so, bo, wo, ao):
                    off.append(off[-1])

        def cat(parts, shape):
            return np.ascontiguousarray(np.concatenate(parts)) if parts else np.zeros(shape)

        self._r_xy, self._r_h, self._r_s, self._r_k = cat(xy, (0, 2)), cat(hd, (0,)), cat(ss, (0,)), cat(kk, (0,))
        self._r_off, self._r_ds = np.array(ro, dtype=np.int64), ds
        self._segs, self._groups = cat(segs, (0, 4)), cat(groups, (0,)).astype(np.int64)
        self._s_off = np.array(so, dtype=np.int64)
        self._boxes, self._b_off = cat(boxes, (0, 4, 2)), np.array(bo, dtype=np.int64)
        self._walls, self._w_off = cat(walls, (0, 4)), np.array(wo, dtype=np.int64)
        self._acts, self._a_off = cat(acts, (0, 9)), np.array(ao, dtype=np.int64)
        self._a_bound = np.array(bound, dtype=float)
        for i in range(n):
            if self._fast[i]:
                self._cores[i].world.actor_table = self._acts[ao[i]:ao[i + 1]]
        self._rebuild_extras()
        self._dirty = False

    def _rebuild_extras(self) -> None:
        """The observation blocks' route tables of the fast sub-envs whose blocks the kernels write
        (``_batched``): those with blocks of the first such sub-env's config on a route whose arc
        lengths strictly increase (where numpy's interpolation has one interval per point); the others
        fill their blocks with the env's own ``ObservationBlocks.fill``. Then the same for the
        criteria reward (:meth:`_rebuild_criteria`)."""
        n = self.num_envs
        self._batched = np.zeros(n, dtype=bool)
        cfg = None
        rs, rx, ry, rh, off = [], [], [], [], [0]
        self._bk_cruise = np.zeros(n)
        for i in range(n):
            core = self._cores[i]
            b = core._blocks if self._fast[i] else None
            if b is not None and b.size and (cfg is None or b.config == cfg) and b.route_increasing:
                cfg = b.config
                self._batched[i] = True
                self._bk_cruise[i] = min(max(b._cruise / b.max_speed_mps, 0.0), 1.0)
                rs.append(b._rs), rx.append(b._rx), ry.append(b._ry), rh.append(b._rh)
                off.append(off[-1] + len(b._rs))
            else:
                off.append(off[-1])
        self._rebuild_criteria()
        # what the env's own modules still add in Python: blocks or a criteria reward not batched
        self._extras = [bool(self._fast[i] and ((self._cores[i]._blocks.size and not self._batched[i])
                                                or (self._cores[i]._criteria is not None and not self._crit[i])))
                        for i in range(n)]
        if cfg is None:
            return
        self._bk_cfg = cfg
        self._bk_codes = np.array([K.BLOCK_CODES[b] for b in cfg.blocks], dtype=np.int64)
        self._bk_d = np.asarray(cfg.lookahead_m, dtype=float)
        self._bk_rs, self._bk_rx, self._bk_ry, self._bk_rh = (np.ascontiguousarray(np.concatenate(t))
                                                              for t in (rs, rx, ry, rh))
        self._bk_off = np.array(off, dtype=np.int64)

    # ------------------------------------------------------------------ gym API
    def _check_open(self) -> None:
        if self.closed:
            raise RuntimeError(f"this {type(self).__name__} is closed: make a new one")

    def _reset_sub_env(self, i: int, seed: int | None = None, options: dict[str, Any] | None = None):
        """Sub-env ``i``'s own reset, its info kept in :attr:`reset_infos`; an error names the sub-env."""
        try:
            obs, info = self.envs[i].reset(seed=seed, options=options)
        except Exception as e:
            msg = f"reset of sub-env {i} (seed {seed}) failed: {e}"
            try:
                err = type(e)(msg)
            except Exception:  # an exception type that takes other arguments
                err = RuntimeError(msg)
            raise err from e
        self.reset_infos[i] = info
        return obs, info

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        self._check_open()
        n = self.num_envs
        seeds = _seeds(seed, n)
        super().reset(seed=int(seed) if isinstance(seed, int | np.integer) else None)
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"reset(options=...) must be a dict (or None), got {type(options).__name__}: "
                            f"{options!r:.80}")
        options = dict(options or {})
        mask = _reset_mask(options.pop("reset_mask", None), n)
        infos: dict[str, Any] = {}
        for i in np.flatnonzero(mask):
            obs, info = self._reset_sub_env(int(i), seeds[i], options or None)
            self._obs[i] = obs
            self._adopt(i)
            self._ended[i] = False
            if self.info_level == "full":
                infos = self._add_info(infos, info, i)
        self._has_reset = True
        return self._obs.copy(), infos

    def _check_actions(self, actions: Any, reset_now: np.ndarray) -> np.ndarray:
        """The actions as an (n, 2) float64 array, or ``ValueError`` saying what is wrong; the action of a
        sub-env reset this step (``reset_now``: next-step autoreset) is ignored, so not checked."""
        n = self.num_envs
        try:
            raw = np.asarray(actions)
        except ValueError as e:  # a ragged list (numpy: "setting an array element with a sequence")
            raise ValueError(f"actions must have shape ({n}, 2): one (acceleration, steering) pair per sub-env; "
                             f"got a ragged sequence {actions!r:.80}") from e
        if raw.dtype.kind not in "iuf":  # as the single env (env._action_values): booleans, complex, text refused
            raise ValueError(f"actions must hold real numbers, got dtype {raw.dtype}: {raw!r:.80}")
        a = raw.astype(np.float64)
        if a.shape != (n, 2):
            raise ValueError(f"actions must have shape ({n}, 2), got {np.shape(actions)}")
        bad = ~np.isfinite(a).all(axis=1) & ~reset_now
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"action of sub-env {i} contains NaN or inf: {a[i].tolist()}")
        return a

    def step(self, actions):
        self._check_open()
        if not self._has_reset:
            raise RuntimeError("call reset() before step()")
        n = self.num_envs
        reset_now = self._ended.copy() if self.autoreset_mode == AutoresetMode.NEXT_STEP else np.zeros(n, dtype=bool)
        a = self._check_actions(actions, reset_now)
        rewards = np.zeros(n)
        term = np.zeros(n, dtype=bool)
        trunc = np.zeros(n, dtype=bool)
        success = np.zeros(n, dtype=bool)
        cost = np.zeros(n)
        contact = np.zeros(n, dtype=bool)
        full = self.info_level == "full"
        infos: dict[str, Any] = {}
        self._step_infos: dict[int, dict[str, Any]] = {}  # a stepped sub-env's whole info (full info, own step)
        self._stalled = np.zeros(n, dtype=bool)
        self.final_infos = [None] * n
        self.final_contacts = [None] * n
        for i in np.flatnonzero(reset_now):
            obs, info = self._reset_sub_env(int(i))
            self._obs[i] = obs
            self._adopt(i)
            if full:
                infos = self._add_info(infos, info, i)
        step_mask = ~reset_now
        fast = np.flatnonzero(step_mask & self._fast)
        if len(fast):
            self._step_fast(fast, a, rewards, term, trunc, success, cost, contact, infos if full else None)
        for i in np.flatnonzero(step_mask & ~self._fast):
            self.step_counts["own_step"] += 1
            obs, r, te, tr, info = self.envs[i].step(a[i].astype(np.float32))
            self._obs[i], rewards[i], term[i], trunc[i] = obs, r, te, tr
            success[i], cost[i], contact[i] = bool(info.get("is_success", False)), info.get("cost", 0.0), bool(
                info.get("contact")
            )
            self._stalled[i] = bool(info.get("stalled", False))
            self._step_infos[i] = info  # (its own whole info: the base of its final info)
            if full:
                infos = self._add_info(infos, info, i)
        contact[fast] = self._contact_code[fast] >= 0  # the episode has had a contact (the single env's info)
        ended = step_mask & (term | trunc)
        self._ended = ended
        if self.autoreset_mode == AutoresetMode.SAME_STEP and ended.any():
            final_obs = np.full(n, None, dtype=object)
            final_info: dict[str, Any] = {}
            for i in np.flatnonzero(ended):
                i = int(i)
                final_obs[i] = self._obs[i].copy()
                last = self._step_infos.get(i, {})  # full info, or a sub-env's own step: the last step's whole info
                flags = {"is_success": bool(success[i]), "cost": float(cost[i]), "contact": bool(contact[i])}
                if self._stalled[i]:  # the criteria reward's stall truncation (reward.py)
                    flags["stalled"] = True
                mix = _mix_of(self.envs[i])
                if mix is not None:  # the training mix: which scenario ended
                    flags["scenario_id"] = mix.env_ids[mix.current]
                self.final_infos[i] = {**last, **flags}
                rest = {k: v for k, v in last.items() if k not in flags}
                final_info = self._add_info(final_info, rest, i) if rest else final_info
                final_info = VectorEnv._add_info(self, final_info, flags, i)  # (the flags: plain batched arrays)
                core = self._cores[i]
                if core is not None and core.world is not None:
                    self.final_contacts[i] = (core._contact, core.world.time_s)
                obs, reset_info = self._reset_sub_env(i)
                self._obs[i] = obs
                self._adopt(i)
                if full:  # as Gymnasium's same-step autoreset: the new episode's reset info in info
                    infos = self._add_info(infos, reset_info, i)
            infos["final_obs"], infos["_final_obs"] = final_obs, ended.copy()
            infos["final_info"], infos["_final_info"] = final_info, ended.copy()
            self._ended = np.zeros(n, dtype=bool)
        infos["is_success"], infos["_is_success"] = success, step_mask
        infos["cost"], infos["_cost"] = cost, step_mask
        infos["contact"], infos["_contact"] = contact, step_mask
        return self._obs.copy(), rewards, term, trunc, infos

    def _step_fast(self, idx, a, rewards, term, trunc, success, cost, contact, infos) -> None:
        if self._dirty:
            self._rebuild()
        cores = [self._cores[i] for i in idx]
        carts = [core._cart for core in cores]
        worlds = [core.world for core in cores]
        wheelbase, steer_max, rate_max, accel_max, brake_max, speed_max, reach = self._cart_consts
        sim = cores[0].sim_config
        dt, nsub, stop = sim.dt_physics_s, sim.substeps, sim.terminate_on_contact
        span = nsub * dt
        m = len(idx)
        state = np.array([(c.x, c.y, c.heading, c.speed, c.steer, c.odometer_m) for c in carts])
        prev = np.array([(e._route_idx, e._s, e._prev_accel, e._cart.steer) for e in cores])
        cmds, u = self._commands(cores, a[idx], sim.dt_control_s, state[:, 3])
        starts = [w.advance_scripts(span) for w in worlds]
        moving = [(ac.x, ac.y, ac.heading, ac.vx, ac.vy) for w in worlds for ac in w.actors]
        if moving and len(moving) == len(self._acts):  # every actor table at once (world.actor_table are views)
            self._acts[:, 1:6] = moving
        elif moving:  # some fast sub-envs reset instead of stepping
            for w in worlds:
                update_actor_table(w.actor_table, w.actors)
        rows, skip, pose = K.substeps_batch(
            idx, state, cmds, self._clear, self._acts, self._a_off, nsub, dt,
            wheelbase, steer_max, rate_max, accel_max, brake_max, speed_max, reach, K.CLEARANCE_MARGIN_M,
        )
        contacts = self._move(idx, cores, worlds, starts, rows, skip, pose, nsub, dt, stop)
        new_contact = contacts[:, 0] > 0
        after = np.array([(c.x, c.y, c.heading, c.speed, c.steer, c.accel) for c in carts])
        if self._noisy:
            noise = np.array([core.np_random.normal(0.0, self._noise_std, len(self._angles)) for core in cores])
        else:
            noise = np.zeros((m, 0))
        scan = np.empty((m if self.render_mode is not None else 0, len(self._angles)))  # the ranges to render
        out, terms = K.observe_batch(
            idx, after, prev, contacts, self._obs,
            self._r_xy, self._r_h, self._r_s, self._r_k, self._r_off, self._r_ds,
            self._segs, self._groups, self._s_off, self._boxes, self._b_off, self._walls, self._w_off,
            self._acts, self._a_off, self._angles, noise, self._params, self._reward_w, 2.0,
            scan,
        )
        rewards[idx] = out[:, K.OUT_REWARD_NO_GOAL]
        cost[idx] = out[:, K.OUT_COST]
        contact[idx] = new_contact
        self._clear[idx] = out[:, K.OUT_CLEARANCE]
        if stop:
            term[idx] = new_contact
        s_l = out[:, K.OUT_S].tolist()
        i_l = out[:, K.OUT_IDX].astype(np.int64).tolist()
        near_l = out[:, K.OUT_NEAR_GOAL].tolist()
        s_before = prev[:, 1].tolist()
        goal_max = sim.goal_max_offset_m
        limits = self._limits
        render = self.render_mode is not None
        batched, crit, extras = self._batched, self._crit, self._extras
        for j in range(m):
            core, c, e = cores[j], carts[j], idx[j]
            core._route_idx, core._s = i_l[j], s_l[j]
            core._prev_accel = c.accel
            core._steps += 1
            for count in self._counters[e]:
                count()
            if near_l[j] > 0.0 and self._arrived(core, goal_max):
                success[e] = term[e] = True
                terms[j, 1] = getattr(core.reward_config, "goal", 0.0)
                total = 0
                for v in terms[j].tolist():  # GreenhouseEnv.step's env.sum_terms
                    total = total + v
                rewards[e] = total
            if extras[e]:
                self._own_extras(core, e, out[j].tolist(), s_before[j], rewards, term, trunc, success, new_contact[j],
                                 not batched[e], not crit[e])
            limit = limits[e]
            if limit is not None and core._steps >= limit:
                trunc[e] = True
            if render:
                core._last_scan = scan[j]
        self._fill_blocks(idx, np.flatnonzero(batched[idx]), after, out, u)
        self._criteria_rewards(idx, np.flatnonzero(crit[idx]), out, s_l, s_before, rewards, term, trunc, success,
                               new_contact, cores, stop)
        if infos is not None:
            self._full_info(idx, out, terms, infos, s_before, success, new_contact)

    def _rebuild_criteria(self) -> None:
        """The fast sub-envs whose criteria reward the kernel computes (``_crit``): those with the
        first such sub-env's reward config, steering rate and control step."""
        self._crit = np.zeros(self.num_envs, dtype=bool)
        key = None
        for i in range(self.num_envs):
            core = self._cores[i]
            rc = core._criteria if self._fast[i] else None
            if rc is None:
                continue
            k = (rc.config, rc.max_steer_rate, rc.dt)
            if key is None:
                key = k
                self._crit_params = np.array([float(getattr(rc.config, f)) for f in K.CRITERIA_PARAMS])
                self._crit_consts = (float(rc.max_steer_rate), float(rc.dt))
            self._crit[i] = k == key

    def _criteria_rewards(self, idx, sel, out, s_l, s_before, rewards, term, trunc, success, contact, cores,
                          stop) -> None:
        """The criteria reward, termination and stall truncation of the sub-envs ``idx[sel]`` (``_crit``;
        ``sel``: their rows in this step's arrays), by :func:`vector_kernels.criteria_batch`, as
        ``GreenhouseEnv._step_criteria`` (reward.py) does them."""
        if not len(sel):
            return
        envs = idx[sel]
        sel_l = sel.tolist()
        crits = [cores[j]._criteria for j in sel_l]
        ds = np.array([s_l[j] - s_before[j] for j in sel_l])
        speed = np.array([cores[j]._cart.speed for j in sel_l])
        cruise = np.array([cores[j].episode.cruise_speed_mps for j in sel_l], dtype=float)
        stood = np.array([c.stood_s for c in crits], dtype=float)
        o = out[sel]
        reward, ended, stalled = K.criteria_batch(
            ds, speed, cruise, o[:, K.OUT_LATERAL], o[:, K.OUT_LONG], o[:, K.OUT_COST], o[:, K.OUT_JERK],
            o[:, K.OUT_STEER_RATE], success[envs], contact[sel], stood, self._crit_params, *self._crit_consts, 2.0,
            bool(stop),
        )
        rewards[envs], term[envs] = reward, ended
        for c, v in zip(crits, stood.tolist(), strict=True):
            c.stood_s = v
        if stalled.any():
            trunc[envs[stalled]] = True
            self._stalled[envs[stalled]] = True

    def _fill_blocks(self, idx: np.ndarray, sel: np.ndarray, after: np.ndarray, out: np.ndarray, u: np.ndarray) -> None:
        """The observation blocks of the sub-envs ``envs = idx[sel]`` (``_batched``), written by the kernels
        as ``ObservationBlocks.fill`` writes them from the same info: the cart's pose and speed
        (``after``'s rows ``sel``), its arc length on the route (``out``'s), the perception list
        (nearest objects first) and the previous action (the clipped actions ``u``)."""
        if not len(sel):
            return
        envs = idx[sel]
        cfg = self._bk_cfg
        n_obj = cfg.n_objects
        pose = after[sel, :3].copy()
        pose[:, 2] = (pose[:, 2] + math.pi) % (2 * math.pi) - math.pi  # Python's float % (numpy's remainder)
        speed = after[sel, 3]
        s_m = out[sel, K.OUT_S]
        prev = u[sel]
        cruise = self._bk_cruise[envs]
        sub = self._bk_off
        objects, n_seen, unsure = K.perceived_batch(envs, after[sel, :2], after[sel, 2], self._params[1], self._acts,
                                                    self._a_off, self._a_bound, self._perception_m, n_obj)
        for j in np.flatnonzero(unsure).tolist():  # an actor at the reach, two at one distance: Python's hypot decides
            core = self._cores[int(envs[j])]
            c = core._cart
            rows = _perceived_rows(core, c.x, c.y)
            n_seen[j] = min(len(rows), n_obj)
            objects[j] = 0.0
            for i, r in enumerate(rows[:n_obj]):
                objects[j, i] = r[1:]
        look, head = K.lookahead_batch(pose, s_m, self._bk_d, self._bk_rs, self._bk_rx, self._bk_ry, self._bk_rh,
                                 sub[envs], sub[envs + 1], cfg.lookahead_scale_m)
        K.blocks_batch(self._obs, envs, self._cores[int(envs[0])]._n_base, self._bk_codes, pose, speed, look,
                       np.sin(head), np.cos(head), objects, n_seen, prev, cruise, n_obj, cfg.object_scale_m,
                       cfg.object_speed_scale_mps, cfg.object_size_scale_m)

    @staticmethod
    def _arrived(core: GreenhouseEnv, goal_max: float) -> bool:
        """The second half of ``GreenhouseEnv._arrived`` (the kernel did the first), in Python: its
        ``math.hypot`` is Python's own algorithm, not libm's."""
        gx, gy = core._route.goal_xy
        c = core._cart
        return math.hypot(c.x - gx, c.y - gy) <= goal_max

    def _commands(self, cores, actions, dtc, speeds) -> tuple[np.ndarray, np.ndarray]:
        """(m, 2) acceleration commands and steering targets from the actions, as ``step`` maps them:
        clipped to [-1, 1], a speed setpoint turned into its acceleration action (actions.py) where
        the env's action_mode is ``speed`` (``speeds``: the carts' before the step), then
        ``cart.action_to_controls``; and the clipped actions (the previous action of the next step)."""
        _, steer_max, _, accel_max, brake_max, speed_max, _ = self._cart_consts
        clipped = np.clip(actions, -1.0, 1.0)
        for core, pair in zip(cores, clipped.tolist(), strict=True):
            core._prev_action = tuple(pair)
        u = clipped.copy()
        speed_mode = np.array([core.action_mode == "speed" for core in cores])
        if speed_mode.any():  # actions.speed_to_accel_action, element by element (the same float operations)
            speed = speeds[speed_mode]
            accel = (0.5 * (u[speed_mode, 0] + 1.0) * speed_max - speed) / dtc
            u[speed_mode, 0] = np.where(accel >= 0.0, np.minimum(accel / accel_max, 1.0),
                                        np.maximum(accel / brake_max, -1.0))
        cmds = np.empty(u.shape)
        cmds[:, 0] = u[:, 0] * np.where(u[:, 0] >= 0.0, accel_max, brake_max)
        cmds[:, 1] = u[:, 1] * steer_max
        return cmds, clipped

    def _own_extras(self, core, e, o, s_before, rewards, term, trunc, success, contact, blocks, criteria) -> None:
        """What the env's own modules add to a step, called as its step calls them, where the kernels
        do not (``blocks``, ``criteria``: for this sub-env): the extra observation blocks
        (observation.py) and the criteria reward (reward.py)."""
        c = core._cart
        if blocks and core._blocks.size:
            cart = {"x_m": c.x, "y_m": c.y, "heading_rad": (c.heading + math.pi) % (2 * math.pi) - math.pi,
                    "speed_mps": c.speed, "steer_rad": c.steer, "accel_mps2": c.accel, "odometer_m": c.odometer_m}
            perception = perceive(core.sensor_config, core._lidar.mount(c.x, c.y, c.heading), core._actors)
            core._blocks.fill(self._obs[e, core._n_base :], cart, core._s, perception, core._prev_action)
        if criteria and core._criteria is not None:
            gap = o[K.OUT_LONG]
            terms = core._criteria.terms(
                core._s - s_before, c.speed, core.episode.cruise_speed_mps, o[K.OUT_LATERAL], gap, o[K.OUT_COST],
                o[K.OUT_JERK], o[K.OUT_STEER_RATE], bool(success[e]), bool(contact),
            )  # fmt: skip
            rewards[e] = sum_terms(terms)
            terminated = bool(success[e]) or (bool(contact) and core.sim_config.terminate_on_contact)
            term[e] = terminated
            if not terminated and core._criteria.stalled(c.speed, gap):
                trunc[e] = True
                self._stalled[e] = True

    def _move(self, idx, cores, worlds, starts, rows, skip, pose, nsub, dt, stop) -> np.ndarray:
        """Each cart over its substeps: coasted where no contact can begin, else through pymunk.
        Returns (m, 2): a new contact in the step (0/1), the episode's first contact class."""
        skip_l = skip.tolist()
        n_skip = sum(skip_l)
        self.step_counts["coasted"] += n_skip
        self.step_counts["pymunk"] += len(skip_l) - n_skip
        contacts = np.zeros((len(skip_l), 2), dtype=np.int64)
        contacts[:, 1] = self._contact_code[idx]
        pose_l = pose.tolist()
        span = nsub * dt
        for j, world in enumerate(worlds):
            if skip_l[j]:
                x, y, h = pose_l[j]
                world.coast(rows[j, -1].tolist(), x, y, h, nsub, dt)
                continue
            core = cores[j]
            world.place_actors(starts[j])
            n_contacts = len(world.contacts)
            world.run_substeps(rows[j].tolist(), dt, world.time_s + span, stop)
            if len(world.contacts) > n_contacts:
                contacts[j, 0] = 1
                if core._contact is None:
                    ct = world.contacts[n_contacts]
                    core._contact = {"kind": ct.kind, "name": ct.name, "time_s": ct.time_s}
                    code = K.CONTACT_CODES.get(ct.kind, K.CONTACT_CODES["unknown"])
                    self._contact_code[idx[j]] = contacts[j, 1] = code
        return contacts

    def _full_info(self, idx, out, terms, infos, s_before, success, new_contact) -> None:
        """The single env's per-step info of the fast sub-envs, as batched arrays (the reward terms of
        a criteria reward as ``CriteriaReward.terms`` names them, from the step's figures)."""
        for j, i in enumerate(idx):
            core = self._cores[i]
            c = core._cart
            o = out[j].tolist()
            route = core._route
            if core._criteria is not None:
                reward_terms = core._criteria.terms(
                    o[K.OUT_S] - s_before[j], c.speed, core.episode.cruise_speed_mps, o[K.OUT_LATERAL], o[K.OUT_LONG],
                    o[K.OUT_COST], o[K.OUT_JERK], o[K.OUT_STEER_RATE], bool(success[i]), bool(new_contact[j]),
                )  # fmt: skip
            else:
                reward_terms = dict(zip(K.TERM_NAMES, terms[j].tolist(), strict=True))
            info = {
                "time_s": core.world.time_s,
                "cart": {
                    "x_m": c.x, "y_m": c.y, "heading_rad": (c.heading + math.pi) % (2 * math.pi) - math.pi,
                    "speed_mps": c.speed, "steer_rad": c.steer, "accel_mps2": c.accel, "odometer_m": c.odometer_m,
                    "steer_rate_radps": o[K.OUT_STEER_RATE], "jerk_mps3": o[K.OUT_JERK],
                },
                "perception": perceive(core.sensor_config, core._lidar.mount(c.x, c.y, c.heading), core._actors),
                "route": {
                    "s_m": o[K.OUT_S], "length_m": route.length_m, "cross_track_m": o[K.OUT_LATERAL],
                    "heading_error_rad": o[K.OUT_HERR], "progress": o[K.OUT_S] / route.length_m,
                    "index": int(o[K.OUT_IDX]),
                },
                "safety": {
                    "gap_person_m": o[K.OUT_GAP_PERSON], "gap_agv_m": o[K.OUT_GAP_AGV],
                    "gap_crops_m": o[K.OUT_GAP_CROPS], "gap_static_m": o[K.OUT_GAP_STATIC],
                    "long_gap_m": o[K.OUT_LONG], "long_gap_person_m": o[K.OUT_LONG_PERSON],
                    "long_gap_agv_m": o[K.OUT_LONG_AGV], "nearest_track_id": int(o[K.OUT_NEAREST]),
                },
                "contact_detail": core._contact,
                "reward_terms": reward_terms,
            }
            self._add_info(infos, info, i)
            self._step_infos[int(i)] = info

    def _add_info(self, vector_infos: dict[str, Any], env_info: dict[str, Any], env_num: int) -> dict[str, Any]:
        """Gymnasium's batching of a sub-env's info (``VectorEnv._add_info``), made total: values that
        are a dict or None (a contact) and arrays whose shape differs between sub-envs (a route, a
        map) go into object arrays (one entry per sub-env), where Gymnasium's own batching raises."""
        odd = {k: v for k, v in env_info.items() if k in _OBJECT_INFO_KEYS or (
            isinstance(v, np.ndarray) and isinstance(vector_infos.get(k), np.ndarray)
            and (vector_infos[k].dtype == object or vector_infos[k].shape[1:] != v.shape))}
        plain = {k: v for k, v in env_info.items() if k not in odd}
        vector_infos = super()._add_info(vector_infos, plain, env_num) if plain else vector_infos
        for key, value in odd.items():
            arr = vector_infos.get(key)
            if not (isinstance(arr, np.ndarray) and arr.dtype == object and arr.shape == (self.num_envs,)):
                old = arr
                arr = np.full(self.num_envs, None, dtype=object)
                if isinstance(old, np.ndarray):  # the sub-envs before, stacked: one entry each
                    for i in np.flatnonzero(vector_infos.get(f"_{key}", np.zeros(self.num_envs, bool))):
                        arr[i] = old[i]
                vector_infos[key] = arr
                vector_infos.setdefault(f"_{key}", np.zeros(self.num_envs, dtype=bool))
            arr[env_num] = value
            vector_infos[f"_{key}"][env_num] = True
        return vector_infos

    # ------------------------------------------------------------------ the rest of the API
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        return tuple(e.render() for e in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        for e in self.envs:
            e.close()

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """``getattr(sub_env, name)(*args, **kwargs)`` (or the attribute) for every sub-env."""
        out = []
        for e in self.envs:
            f = e.get_wrapper_attr(name) if isinstance(e, gym.Wrapper) else getattr(e, name)
            out.append(f(*args, **kwargs) if callable(f) else f)
        self._refresh()
        return tuple(out)

    def get_attr(self, name: str) -> tuple[Any, ...]:
        return tuple(e.get_wrapper_attr(name) if isinstance(e, gym.Wrapper) else getattr(e, name) for e in self.envs)

    def set_attr(self, name: str, values: Any) -> None:
        if not isinstance(values, list | tuple):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(f"set_attr({name!r}, ...) got {len(values)} values for {self.num_envs} sub-envs "
                             "(give one value for all, or a list or tuple of one per sub-env)")
        self._set_all_or_none(name, dict(enumerate(values)))

    def _set_all_or_none(self, name: str, values: dict[int, Any]) -> None:
        """``values[i]`` set as ``name`` on sub-env ``i``, all or none: a value a sub-env refuses
        (:meth:`GreenhouseEnv.check_configs`, on every sub-env) is kept by no sub-env, the error raised;
        then the kernels take the configs again (:meth:`_refresh`). :meth:`set_attr`'s, and the SB3
        adapter's (``baselines.native_vec_env.NativeVecEnv.set_attr``, on some of the sub-envs)."""
        olds = {}
        for i in values:
            e = self.envs[i]
            try:
                olds[i] = e.get_wrapper_attr(name) if isinstance(e, gym.Wrapper) else getattr(e, name)
            except AttributeError:
                olds[i] = _MISSING
        try:  # all or none: a value a sub-env refuses (GreenhouseEnv.check_configs) is kept by no sub-env
            for i, v in values.items():
                _set(self.envs[i], name, v)
            for i, e in enumerate(self.envs):
                core = self._cores[i] if self._cores[i] is not None else e.unwrapped
                if isinstance(core, GreenhouseEnv):
                    core.check_configs()
        except Exception:
            for i, old in olds.items():
                if old is not _MISSING:
                    _set(self.envs[i], name, old)
            raise
        self._refresh()

    def _refresh(self) -> None:
        """After ``call`` or ``set_attr`` (which may change a sub-env's configs mid-episode): the kernels'
        constants taken again from the first sub-env the kernels may step, which sub-envs they step
        decided again, the tables rebuilt at the next step; the episodes' own state is left alone. Each
        sub-env takes its new configs first (``GreenhouseEnv.sync_configs``: what the single env does at
        its next step; a change that cannot apply mid-episode is refused there, naming it)."""
        for core in self._cores:
            if core is not None:
                core.sync_configs()
        self._consts.clear()
        for i in range(self.num_envs):
            core = self._cores[i]
            self._fast[i] = core is not None and _fast_ok(core) and self._same_config(core)
        self._clear[:] = -1.0  # a new cart or geometry: the next step goes through pymunk
        self._dirty = True


def make_vec(num_envs: int = 1, **kwargs: Any) -> GreenhouseVectorEnv:
    """``vector_entry_point`` of ``GreenSpray/Greenhouse-v0``."""
    return GreenhouseVectorEnv(num_envs, **kwargs)
