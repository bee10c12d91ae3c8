"""The ``criteria`` reward: terms that rank behaviour the way the scenarios' pass criteria do.

``GreenhouseEnv(reward_mode="criteria", reward={...})`` uses :class:`CriteriaRewardConfig` (the
default ``reward_mode="shaped"`` keeps :class:`greenspray_env.env.RewardConfig`, the v0 reward).
All weights are ours; the speed rule is the paper's (SPEC.md "Speed limit": slow down inside
Ds = 2.0 m, stand with >= 1.2 m kept). Per control step of ``dt`` s, with ``ds`` the route progress:

- ``progress``: ``+progress_per_m * min(ds, v_cruise dt)``: progress counts up to the cruise speed only;
- ``tracking``: ``+tracking_per_m * exp(-(e / tracking_scale_m)^2) * min(ds, v_cruise dt)``: a
  bounded bonus for progress made on the route (``e`` the cross-track error); nothing for standing;
- ``overspeed``: ``-overspeed_per_mps * max(0, v - v_lim(g)) * dt``, ``v_lim`` 0 at a predicted
  longitudinal gap ``g <= 1.2 m``, the cruise speed at ``g >= 2 m``, linear between (``g`` is
  ``info["safety"]["long_gap_m"]``, which counts crossing objects predicted to enter the path);
- ``goal``: ``+goal`` once, on arrival; ``contact``: ``-contact`` once, on contact;
- ``violation``: ``-violation * cost * dt``; ``harsh_accel``, ``harsh_steer``: as in the shaped
  reward; ``time``: ``-time * dt``.

``stall_truncate_s`` (optional, off at 0): truncate the episode once the cart has stood
(speed < ``stall_speed_mps``) for that long with the way clear (``g >= 2 m``): a policy that
stalls in an empty aisle stops eating training steps.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from greenspray_env.validation import _is_real

REWARD_MODES: tuple[str, ...] = ("shaped", "criteria")


@dataclass(frozen=True)
class CriteriaRewardConfig:
    """Weights of the ``criteria`` reward (all ours) and its optional stall truncation."""

    progress_per_m: float = 1.0  # + per metre of progress, counted up to the cruise speed
    tracking_per_m: float = 0.3  # + per metre of progress made on the route (Gaussian in cross-track)
    tracking_scale_m: float = 0.15  # the route criterion's tracking bound
    overspeed_per_mps: float = 3.0  # - per second per m/s above the gap-dependent limit
    stop_gap_m: float = 1.2  # the limit is 0 at or below this predicted gap (section 6)
    slow_gap_m: float = 2.0  # and the cruise speed at or above this one (Ds, Table 4)
    goal: float = 10.0  # + once, on arrival
    contact: float = 50.0  # - once, on contact
    violation: float = 1.0  # - per second with cost = 1
    harsh_accel: float = 0.005  # - per second of (jerk / 1 m/s^3)^2
    harsh_steer: float = 0.05  # - per second of (steer rate / max steer rate)^2
    time: float = 0.05  # - per second
    stall_truncate_s: float = 0.0  # truncate after this long standing with the way clear (0: never)
    stall_speed_mps: float = 0.05

    def __post_init__(self) -> None:
        bad = []
        for f in fields(self):
            v = getattr(self, f.name)
            if not (_is_real(v) and math.isfinite(v) and v >= 0):
                bad.append(f"{f.name}={v!r} must be a finite number >= 0")
            elif hasattr(v, "item"):  # a numpy scalar: kept as the Python number
                object.__setattr__(self, f.name, v.item())
        if not bad and not (self.slow_gap_m > self.stop_gap_m):
            bad.append(f"slow_gap_m ({self.slow_gap_m}) must be above stop_gap_m ({self.stop_gap_m})")
        if not bad and self.tracking_scale_m <= 0:
            bad.append("tracking_scale_m must be > 0")
        if bad:
            raise ValueError("invalid CriteriaRewardConfig: " + "; ".join(bad))


def criteria_config(value: CriteriaRewardConfig | Mapping[str, Any] | None) -> CriteriaRewardConfig:
    if value is None:
        return CriteriaRewardConfig()
    if isinstance(value, CriteriaRewardConfig):
        return value
    if isinstance(value, Mapping):
        valid = {f.name for f in fields(CriteriaRewardConfig)}
        unknown = sorted(set(value) - valid)
        if unknown:
            raise ValueError(f"unknown criteria reward option(s) {unknown}; valid: {sorted(valid)}")
        return CriteriaRewardConfig(**value)
    raise TypeError(
        f"with reward_mode='criteria', reward must be a CriteriaRewardConfig or a mapping of its fields, "
        f"got {type(value).__name__}"
    )


def gap_speed_limit(gap_m: float, cruise_mps: float, rc: CriteriaRewardConfig) -> float:
    """The paper's rule as a limit: 0 at ``stop_gap_m``, the cruise speed at ``slow_gap_m`` and beyond."""
    if gap_m >= rc.slow_gap_m:
        return cruise_mps
    if gap_m <= rc.stop_gap_m:
        return 0.0
    return cruise_mps * (gap_m - rc.stop_gap_m) / (rc.slow_gap_m - rc.stop_gap_m)


class CriteriaReward:
    """The terms of one step (:meth:`terms`) and the stall clock (:meth:`stalled`)."""

    def __init__(self, config: CriteriaRewardConfig, max_steer_rate_radps: float, dt_s: float) -> None:
        self.config = config
        self.max_steer_rate = max_steer_rate_radps
        self.dt = dt_s
        self.stood_s = 0.0

    def reset(self) -> None:
        self.stood_s = 0.0

    def retarget(self, config: CriteriaRewardConfig, max_steer_rate_radps: float) -> None:
        """New weights (and steering-rate scale) from the next step; the stall clock runs on."""
        self.config = config
        self.max_steer_rate = max_steer_rate_radps

    def terms(
        self,
        ds_m: float,
        speed_mps: float,
        cruise_mps: float,
        cross_track_m: float,
        long_gap_m: float,
        cost: float,
        jerk_mps3: float,
        steer_rate_radps: float,
        success: bool,
        contact: bool,
    ) -> dict[str, float]:
        rc, dt = self.config, self.dt
        ds = min(ds_m, cruise_mps * dt)
        excess = max(0.0, speed_mps - gap_speed_limit(long_gap_m, cruise_mps, rc))
        e = cross_track_m / rc.tracking_scale_m
        return {
            "progress": rc.progress_per_m * ds,
            "tracking": rc.tracking_per_m * math.exp(-e * e) * max(ds, 0.0),
            "overspeed": -rc.overspeed_per_mps * excess * dt,
            "goal": rc.goal if success else 0.0,
            "contact": -rc.contact if contact else 0.0,
            "violation": -rc.violation * cost * dt,
            "harsh_accel": -rc.harsh_accel * jerk_mps3 * jerk_mps3 * dt,
            "harsh_steer": -rc.harsh_steer * (steer_rate_radps / self.max_steer_rate) ** 2 * dt,
            "time": -rc.time * dt,
        }

    def stalled(self, speed_mps: float, long_gap_m: float) -> bool:
        """Advance the stall clock by one step; True once it reaches ``stall_truncate_s`` (if set)."""
        rc = self.config
        if rc.stall_truncate_s <= 0:
            return False
        if speed_mps < rc.stall_speed_mps and long_gap_m >= rc.slow_gap_m:
            self.stood_s += self.dt
        else:
            self.stood_s = 0.0
        return self.stood_s >= rc.stall_truncate_s - 1e-9
