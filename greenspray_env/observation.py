"""Optional observation blocks, appended to the env's base vector (lidar + the cart's own state + route features).

``GreenhouseEnv(observation={"blocks": RECOMMENDED_BLOCKS})`` appends, in the order given:

- ``lookahead`` (4 per distance): the route point ``d`` m ahead along the route (default 8
  distances, 0.5 to 8 m): x / 8 m, y / 8 m, sin and cos of the route's heading there minus the
  cart's heading; past the route's end, the goal;
- ``objects`` (9 per object): the ``n_objects`` (default 4) nearest perceived objects, nearest
  first: present (1; padding 0), x / 8 m, y / 8 m, relative velocity (the object's minus the
  cart's) along x and y / 3 m/s, length and width / 4 m, is person, is AGV;
- ``prev_action`` (2): the previous action as the env applied it (clipped; zeros after reset);
- ``cruise`` (1): the episode's cruise speed / max speed.

Frames: the cart's (origin the rear-axle centre, x forward, y left).
Every value is clipped to its bounds (``[-1, 1]``, ``[0, 1]`` for flags and sizes). The blocks
are all ours (SPEC.md leaves the observation open: "other observation kinds may be offered").

Each block is a function of data every policy is given (``info`` at reset: ``route_xy``,
``cruise_speed_mps``; each step: ``info["cart"]``, ``info["perception"]``, ``info["route"]["s_m"]``)
and of the policy's own previous action, so a policy trained with blocks can be driven on an env
without them: :class:`ObservationAdapter` rebuilds the same vector, bit for bit, from the default
env's observation and info (the harness runs every policy on the default env).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from greenspray_env.validation import _plain

#: The blocks a caller can select, in the order they are documented.
OBS_BLOCKS: tuple[str, ...] = ("lookahead", "objects", "prev_action", "cruise")

#: What the RL recipes use (``baselines/hyperparams``): every block.
RECOMMENDED_BLOCKS: tuple[str, ...] = OBS_BLOCKS

#: 8 distances from 0.5 to 8 m, each 1.49 times the last (denser near the cart).
DEFAULT_LOOKAHEAD_M: tuple[float, ...] = tuple(round(float(d), 3) for d in np.geomspace(0.5, 8.0, 8))

OBJECT_FEATURES = 9
_KIND_PERSON, _KIND_AGV = 7, 8


@dataclass(frozen=True)
class ObservationConfig:
    """Which blocks follow the base vector (default none: the v0 observation), and their scales."""

    blocks: tuple[str, ...] = ()
    lookahead_m: tuple[float, ...] = DEFAULT_LOOKAHEAD_M
    lookahead_scale_m: float = 8.0
    n_objects: int = 4
    object_scale_m: float = 8.0  # positions of objects / this
    object_speed_scale_mps: float = 3.0  # relative velocities / this
    object_size_scale_m: float = 4.0  # lengths and widths / this

    def __post_init__(self) -> None:
        if isinstance(self.blocks, str):  # tuple("cruise") would be its letters
            raise TypeError(f"observation blocks must be a list of names, got the string {self.blocks!r}; "
                            f"valid: {list(OBS_BLOCKS)}")
        object.__setattr__(self, "blocks", tuple(self.blocks))
        object.__setattr__(self, "lookahead_m", tuple(float(d) for d in self.lookahead_m))
        for name in ("lookahead_scale_m", "n_objects", "object_scale_m", "object_speed_scale_mps",
                     "object_size_scale_m"):  # numpy scalars as the Python numbers they equal (bools stay bools)
            if not isinstance(getattr(self, name), np.bool_):
                object.__setattr__(self, name, _plain(getattr(self, name)))
        bad = [b for b in self.blocks if b not in OBS_BLOCKS]
        problems = []
        if bad:
            problems.append(f"unknown observation block(s) {bad}; valid: {list(OBS_BLOCKS)}")
        if len(set(self.blocks)) != len(self.blocks):
            problems.append(f"observation blocks repeat: {list(self.blocks)}")
        la = self.lookahead_m
        increasing = all(b > a for a, b in zip(la, la[1:], strict=False))
        if not la or not increasing or any(not (math.isfinite(d) and d > 0) for d in la):
            problems.append(f"lookahead_m must be increasing positive distances in metres, got {la}")
        if not (isinstance(self.n_objects, int) and not isinstance(self.n_objects, bool) and 1 <= self.n_objects <= 32):
            problems.append(f"n_objects must be an integer in 1..32, got {self.n_objects!r}")
        for name in ("lookahead_scale_m", "object_scale_m", "object_speed_scale_mps", "object_size_scale_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                problems.append(f"{name} must be a positive number, got {v!r}")
        if problems:
            raise ValueError("invalid ObservationConfig: " + "; ".join(problems))

    def block_size(self, block: str) -> int:
        return {
            "lookahead": 4 * len(self.lookahead_m),
            "objects": OBJECT_FEATURES * self.n_objects,
            "prev_action": 2,
            "cruise": 1,
        }[block]

    @cached_property
    def size(self) -> int:  # computed once: the config is frozen
        return sum(self.block_size(b) for b in self.blocks)


def observation_config(value: ObservationConfig | Mapping[str, Any] | Sequence[str] | None) -> ObservationConfig:
    """An :class:`ObservationConfig` from itself, a mapping of its fields, a list of block names, or None."""
    if value is None:
        return ObservationConfig()
    if isinstance(value, ObservationConfig):
        return value
    if isinstance(value, Mapping):
        from dataclasses import fields

        valid = {f.name for f in fields(ObservationConfig)}
        unknown = sorted(set(value) - valid)
        if unknown:
            raise ValueError(f"unknown observation option(s) {unknown}; valid: {sorted(valid)}")
        return ObservationConfig(**value)
    if isinstance(value, str):
        raise TypeError(f"observation blocks must be a list of names, got the string {value!r}")
    if isinstance(value, Sequence):
        return ObservationConfig(blocks=tuple(value))
    raise TypeError(
        "observation must be an ObservationConfig, a mapping of its fields or a list of blocks, "
        f"got {type(value).__name__}"
    )


@dataclass
class ObservationBlocks:
    """Computes the selected blocks; :meth:`reset` once per episode, :meth:`fill` each step."""

    config: ObservationConfig
    max_speed_mps: float
    low: np.ndarray = field(init=False)
    high: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        lows, highs = [], []
        for b in self.config.blocks:
            n = self.config.block_size(b)
            lo = np.full(n, -1.0)
            if b == "objects":
                per = np.array([0, -1, -1, -1, -1, 0, 0, 0, 0], float)
                lo = np.tile(per, self.config.n_objects)
            elif b == "cruise":
                lo = np.zeros(1)
            lows.append(lo)
            highs.append(np.ones(n))
        self.low = np.concatenate(lows).astype(np.float32) if lows else np.zeros(0, np.float32)
        self.high = np.concatenate(highs).astype(np.float32) if highs else np.zeros(0, np.float32)
        self._d = np.asarray(self.config.lookahead_m, float)
        self._cruise = 0.0

    @property
    def size(self) -> int:
        return self.config.size

    def reset(self, route_xy: np.ndarray, cruise_speed_mps: float) -> None:
        self._cruise = float(cruise_speed_mps)
        if route_xy is getattr(self, "_src", None):  # the last episode's route (read-only): its tables stand
            return
        frozen = isinstance(route_xy, np.ndarray) and not route_xy.flags.writeable
        self._src = route_xy if frozen else None
        xy = np.asarray(route_xy, float)
        d = np.diff(xy, axis=0)
        self._rx, self._ry = xy[:, 0].copy(), xy[:, 1].copy()
        self._rs = np.r_[0.0, np.cumsum(np.hypot(d[:, 0], d[:, 1]))]
        head = np.arctan2(d[:, 1], d[:, 0])
        self._rh = np.unwrap(np.r_[head, head[-1]])
        self._increasing: bool | None = None

    @property
    def route_increasing(self) -> bool:
        """Whether the route's arc lengths strictly increase (no repeated point), this episode."""
        if self._increasing is None:
            self._increasing = bool(np.all(np.diff(self._rs) > 0))
        return self._increasing

    def fill(
        self,
        out: np.ndarray,
        cart: Mapping[str, float],
        s_m: float,
        perception: Sequence[Mapping[str, Any]],
        prev_action: tuple[float, float],
    ) -> None:
        """Write the blocks into ``out`` (a float32 view of length :attr:`size`).

        ``cart``: ``x_m, y_m, heading_rad, speed_mps`` (``info["cart"]``); ``s_m``: the cart's arc
        length on the route (``info["route"]["s_m"]``); ``perception``: ``info["perception"]``."""
        cfg = self.config
        x, y, h, v = cart["x_m"], cart["y_m"], cart["heading_rad"], cart["speed_mps"]
        c, s = math.cos(h), math.sin(h)
        k = 0
        for b in cfg.blocks:
            if b == "lookahead":
                sq = np.minimum(s_m + self._d, self._rs[-1])
                px = np.interp(sq, self._rs, self._rx) - x
                py = np.interp(sq, self._rs, self._ry) - y
                dh = np.interp(sq, self._rs, self._rh) - h
                n = len(self._d)
                sc = cfg.lookahead_scale_m
                blk = np.empty((n, 4))
                blk[:, 0] = (c * px + s * py) / sc
                blk[:, 1] = (-s * px + c * py) / sc
                blk[:, 2] = np.sin(dh)
                blk[:, 3] = np.cos(dh)
                out[k : k + 4 * n] = np.clip(blk, -1.0, 1.0).reshape(-1)
                k += 4 * n
            elif b == "objects":
                n = cfg.n_objects
                blk = np.zeros((n, OBJECT_FEATURES))
                rows = []
                for o in perception:
                    dx, dy = o["x_m"] - x, o["y_m"] - y
                    rows.append((math.hypot(dx, dy), dx, dy, o))
                rows.sort(key=lambda r: r[0])  # stable: equal distances keep the perception order
                vcx, vcy = v * c, v * s
                for j, (_, dx, dy, o) in enumerate(rows[:n]):
                    rvx, rvy = o["vx_mps"] - vcx, o["vy_mps"] - vcy
                    blk[j, 0] = 1.0
                    blk[j, 1] = (c * dx + s * dy) / cfg.object_scale_m
                    blk[j, 2] = (-s * dx + c * dy) / cfg.object_scale_m
                    blk[j, 3] = (c * rvx + s * rvy) / cfg.object_speed_scale_mps
                    blk[j, 4] = (-s * rvx + c * rvy) / cfg.object_speed_scale_mps
                    blk[j, 5] = o["length_m"] / cfg.object_size_scale_m
                    blk[j, 6] = o["width_m"] / cfg.object_size_scale_m
                    blk[j, _KIND_PERSON] = 1.0 if o["kind"] == "person" else 0.0
                    blk[j, _KIND_AGV] = 1.0 if o["kind"] == "agv" else 0.0
                np.clip(blk[:, 1:5], -1.0, 1.0, out=blk[:, 1:5])
                np.clip(blk[:, 5:7], 0.0, 1.0, out=blk[:, 5:7])
                out[k : k + OBJECT_FEATURES * n] = blk.reshape(-1)
                k += OBJECT_FEATURES * n
            elif b == "prev_action":
                out[k] = prev_action[0]
                out[k + 1] = prev_action[1]
                k += 2
            else:  # cruise
                out[k] = min(max(self._cruise / self.max_speed_mps, 0.0), 1.0)
                k += 1


class ObservationAdapter:
    """Rebuilds a policy's observation (and action, for ``action_mode="speed"``) on the default env.

    A model trained on ``GreenhouseEnv(observation=..., action_mode=...)`` sees the base vector plus
    its blocks and acts in its action mode; the harness drives every policy on the default env. The
    adapter appends the blocks from ``info`` (:meth:`observe`) and turns the model's action into the
    default env's (:meth:`to_env_action`), with the same functions the env itself uses, so the model
    sees what it saw in training."""

    def __init__(self, config: ObservationConfig, action_mode: str, cart_config: Any, control_hz: float = 10.0):
        from greenspray_env.actions import check_action_mode

        self.config = config
        self.action_mode = check_action_mode(action_mode)
        self.cart_config = cart_config
        self.dt_s = 1.0 / control_hz
        self.blocks = ObservationBlocks(config, cart_config.max_speed_mps)
        self.prev_action = (0.0, 0.0)

    def reset(self, info: Mapping[str, Any]) -> None:
        self.blocks.reset(info["route_xy"], info["cruise_speed_mps"])
        self.prev_action = (0.0, 0.0)

    def observe(self, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        base = np.asarray(obs, dtype=np.float32)
        out = np.empty(len(base) + self.blocks.size, dtype=np.float32)
        out[: len(base)] = base
        self.blocks.fill(out[len(base) :], info["cart"], info["route"]["s_m"], info["perception"], self.prev_action)
        return out

    def to_env_action(self, action: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        """The default (``accel``) env's action for the model's ``action``; remembers it for ``prev_action``."""
        from greenspray_env.actions import speed_to_accel_action

        u0 = min(max(float(action[0]), -1.0), 1.0)
        u1 = min(max(float(action[1]), -1.0), 1.0)
        self.prev_action = (u0, u1)
        if self.action_mode == "speed":
            u0 = speed_to_accel_action(u0, info["cart"]["speed_mps"], self.cart_config, self.dt_s)
        return np.array([u0, u1], dtype=np.float64)  # float64: the converted setpoint, not rounded
