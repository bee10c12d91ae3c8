"""Per-episode metrics from a per-step trace (SPEC.md "Evaluation").

The trace is a list of per-step dicts written by :func:`harness.runner.run_episode` (see
``TRACE_FIELDS``). Everything here is a pure function of it, so records can be recomputed from
saved traces. Definitions that are ours are marked so.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

#: keys of one trace row
TRACE_FIELDS = (
    "time_s",
    "x_m",
    "y_m",
    "heading_rad",
    "speed_mps",
    "steer_rad",
    "accel_mps2",
    "jerk_mps3",
    "steer_rate_radps",
    "odometer_m",
    "cross_track_m",
    "tracking_error_m",
    "s_m",
    "progress",
    "gap_person_m",
    "gap_agv_m",
    "gap_crops_m",
    "gap_static_m",
    "long_gap_m",
    "long_gap_person_m",
    "long_gap_agv_m",
    "cost",
    "contact",
    "is_success",
    "reward",
    "act_ms",
    "plan_ms",
    "control_ms",
    "speed_limit_mps",
    "speed_reason",
)

DECEL_ACCEL_MPS2 = -0.15  # ours: an acceleration below this counts as braking
STANDSTILL_MPS = 0.05  # ours
NEAR_MISS_M = 0.5  # navigation-benchmark convention (footprint gap)
ZONE_M = 2.0  # the paper's safety distance Ds


class PolylineDistance:
    """Distance from points to a polyline (N, 2), to its nearest segment: the tracking error of a
    cart against the path its policy follows."""

    def __init__(self, xy: np.ndarray) -> None:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if len(xy) < 2 or not np.all(np.isfinite(xy)):
            raise ValueError(f"a reference path needs at least two finite points, got shape {xy.shape}")
        self._a = xy[:-1]
        self._d = np.diff(xy, axis=0)
        self._len2 = np.maximum((self._d**2).sum(axis=1), 1e-18)

    def __call__(self, x: float, y: float) -> float:
        px, py = x - self._a[:, 0], y - self._a[:, 1]
        t = np.clip((px * self._d[:, 0] + py * self._d[:, 1]) / self._len2, 0.0, 1.0)
        return float(np.sqrt(np.min((px - t * self._d[:, 0]) ** 2 + (py - t * self._d[:, 1]) ** 2)))


def _arr(trace: Sequence[dict], key: str) -> np.ndarray:
    return np.array([np.nan if r.get(key) is None else float(r[key]) for r in trace], dtype=float)


def _finite_min(a: np.ndarray) -> float | None:
    a = a[np.isfinite(a)]
    return float(a.min()) if a.size else None


def _pct(a: np.ndarray, q: float) -> float | None:
    a = a[np.isfinite(a)]
    return float(np.percentile(a, q)) if a.size else None


def deceleration_onset(trace: Sequence[dict], zone_m: float = ZONE_M, look_m: float = 1.5) -> int | None:
    """Index of the first step where the cart, moving, starts braking with an object ahead
    within ``zone_m + look_m`` (ours: the 'gap when deceleration began' of Figs 12-17)."""
    acc = _arr(trace, "accel_mps2")
    v = _arr(trace, "speed_mps")
    g = _arr(trace, "long_gap_m")
    for k in range(1, len(trace)):
        if acc[k] < DECEL_ACCEL_MPS2 and v[k - 1] > 0.2 and np.isfinite(g[k]) and g[k] < zone_m + look_m:
            return k
    return None


def summarise(trace: Sequence[dict], route_length_m: float, dt_s: float) -> dict[str, Any]:
    """The per-episode figures of SPEC.md "Evaluation" from one trace."""
    if not trace:
        raise ValueError("empty trace: the episode recorded no step")
    last = trace[-1]
    t = _arr(trace, "time_s")
    v = _arr(trace, "speed_mps")
    g_long = _arr(trace, "long_gap_m")
    g_foot = np.fmin(_arr(trace, "gap_person_m"), _arr(trace, "gap_agv_m"))
    contact = next((r["contact"] for r in trace if r.get("contact")), None)
    success = bool(last.get("is_success"))
    xte = np.abs(_arr(trace, "cross_track_m"))
    track = _arr(trace, "tracking_error_m") if "tracking_error_m" in trace[0] else xte
    odo = _arr(trace, "odometer_m") if "odometer_m" in trace[0] else None
    path_len = float(odo[-1]) if odo is not None else float(np.nansum(v) * dt_s)
    onset = deceleration_onset(trace)
    stop_margin = None
    if onset is not None:
        for k in range(onset, len(trace)):
            if v[k] < STANDSTILL_MPS:
                stop_margin = float(g_long[k]) if np.isfinite(g_long[k]) else None
                break
    # time to collision (ours): gap over its closing rate, where it closes
    both = np.isfinite(g_long[1:]) & np.isfinite(g_long[:-1])
    closing = np.zeros(len(g_long) - 1)
    closing[both] = (g_long[:-1][both] - g_long[1:][both]) / dt_s
    ttc = np.full(len(closing), np.inf)
    hit = both & (closing > 1e-3)
    ttc[hit] = g_long[1:][hit] / closing[hit]
    near = g_foot < NEAR_MISS_M
    near_misses = int(np.sum(near[1:] & ~near[:-1]) + (1 if near[0] else 0))
    progress = float(last.get("progress", 0.0))
    return {
        "steps": len(trace),
        "duration_s": float(t[-1]),
        "success": success,
        "collision": contact is not None,
        "collision_with": None if contact is None else f"{contact['kind']}:{contact['name']}",
        "time_to_goal_s": float(t[-1]) if success else None,
        "path_length_m": path_len,
        "route_completion": min(1.0, progress),
        "path_efficiency": (min(1.0, route_length_m / path_len) if success and path_len > 0 else None),
        "min_gap_person_m": _finite_min(_arr(trace, "gap_person_m")),
        "min_gap_agv_m": _finite_min(_arr(trace, "gap_agv_m")),
        "min_gap_crops_m": _finite_min(_arr(trace, "gap_crops_m")),
        "min_long_gap_m": _finite_min(g_long),
        "decel_gap_m": None if onset is None or not np.isfinite(g_long[onset]) else float(g_long[onset]),
        "decel_time_s": None if onset is None else float(t[onset]),
        "stop_margin_m": stop_margin,
        "xte_mean_m": float(np.nanmean(xte)),
        "xte_max_m": float(np.nanmax(xte)),
        # ours: against the path the policy follows (its own plan where it has one, else the route)
        "tracking_error_mean_m": float(np.nanmean(track)),
        "tracking_error_max_m": float(np.nanmax(track)),
        "peak_jerk_mps3": float(np.nanmax(np.abs(_arr(trace, "jerk_mps3")))),
        "peak_steer_rate_degps": math.degrees(float(np.nanmax(np.abs(_arr(trace, "steer_rate_radps"))))),
        "act_ms_median": _pct(_arr(trace, "act_ms"), 50),
        "act_ms_p95": _pct(_arr(trace, "act_ms"), 95),
        "plan_ms_median": _pct(_arr(trace, "plan_ms"), 50),
        "plan_ms_p95": _pct(_arr(trace, "plan_ms"), 95),
        "control_ms_median": _pct(_arr(trace, "control_ms"), 50),
        "control_ms_p95": _pct(_arr(trace, "control_ms"), 95),
        "safety_cost": float(np.nansum(_arr(trace, "cost"))),
        "min_ttc_s": (float(ttc.min()) if np.isfinite(ttc).any() else None),
        "time_in_2m_zone_s": float(np.sum(g_long < ZONE_M) * dt_s),
        "near_misses": near_misses,
        "stalled_time_s": float(np.sum(v < STANDSTILL_MPS) * dt_s),
    }
