"""Per-episode figures from an :class:`~scenarios.record.Episode` (SPEC.md "Evaluation").

Everything here reads the episode through :mod:`scenarios.record`: its readings (onset, stop,
standstill, gaps) and its thresholds (the episode's own ``SafetyConfig`` and ``CriteriaConfig``),
so the table's columns measure what the verdicts judge. Records can be recomputed from saved
traces (:func:`scenarios.record.Episode` of a trace, then :func:`summarise`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from scenarios.record import TRACE_FIELDS, Episode  # noqa: F401  (TRACE_FIELDS: the trace schema, re-exported)


class PolylineDistance:
    """Distance from points to a polyline (N, 2), to its nearest segment: the cross-track error of
    a cart against a path (the task's route, or the policy's own plan)."""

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


def _finite_min(a: np.ndarray) -> float | None:
    a = a[np.isfinite(a)]
    return float(a.min()) if a.size else None


def _finite_max(a: np.ndarray) -> float | None:
    a = a[np.isfinite(a)]
    return float(a.max()) if a.size else None


def _finite_mean(a: np.ndarray) -> float | None:
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else None


def _pct(a: np.ndarray, q: float) -> float | None:
    a = a[np.isfinite(a)]
    return float(np.percentile(a, q)) if a.size else None


def summarise(ep: Episode) -> dict[str, Any]:
    """The per-episode figures of SPEC.md "Evaluation" from one episode."""
    last = ep.steps[-1]
    t, v = ep.t, ep.v
    dt = ep.dt_s
    g_long = ep.long_gap()
    g_foot = ep.footprint_gap()
    contact = ep.contact()
    success = ep.succeeded
    xte = np.abs(ep.col("cross_track_m"))
    xte_plan = np.abs(ep.col("xte_plan_m")) if ep.has("xte_plan_m") else np.array([math.nan])
    odo = ep.col("odometer_m") if ep.has("odometer_m") else None
    path_len = float(odo[-1]) if odo is not None else float(np.nansum(v) * dt)
    onset = ep.onset(g_long)
    stop = ep.first_stop(g_long)
    # time to collision (ours): gap over its closing rate, where it closes
    both = np.isfinite(g_long[1:]) & np.isfinite(g_long[:-1])
    closing = np.zeros(len(g_long) - 1)
    closing[both] = (g_long[:-1][both] - g_long[1:][both]) / dt
    ttc = np.full(len(closing), np.inf)
    hit = both & (closing > 1e-3)
    ttc[hit] = g_long[1:][hit] / closing[hit]
    near = g_foot < ep.config.near_miss_m
    near_misses = int(np.sum(near[1:] & ~near[:-1]) + (1 if near[0] else 0))
    progress = float(last.get("progress") or 0.0)
    route_length = ep.route_length_m
    col = lambda k: ep.col(k, math.nan)  # noqa: E731  (figures a trace may lack: NaN)
    return {
        "steps": len(ep),
        "duration_s": float(t[-1]),
        "success": success,
        "collision": contact is not None,
        "collision_with": None if contact is None else f"{contact.kind}:{contact.name}",
        "timeout": ep.ended_by_time_limit(),
        "stuck": ep.stuck(),
        "time_to_goal_s": float(t[-1]) if success else None,
        "path_length_m": path_len,
        "route_completion": float(min(1, progress)),
        "path_efficiency": (
            float(min(1, route_length / path_len)) if success and path_len > 0 and route_length is not None else None
        ),
        "min_gap_person_m": _finite_min(col("gap_person_m")),
        "min_gap_agv_m": _finite_min(col("gap_agv_m")),
        "min_gap_crops_m": _finite_min(col("gap_crops_m")),
        "min_long_gap_m": _finite_min(g_long),
        "decel_gap_m": onset.gap_m,
        "decel_time_s": onset.time_s,
        "stop_margin_m": None if stop is None else float(g_long[stop]),
        # to the task's route (every policy) and to the policy's own plan (where it has one)
        "xte_mean_m": float(np.nanmean(xte)),
        "xte_max_m": float(np.nanmax(xte)),
        "xte_plan_mean_m": _finite_mean(xte_plan),
        "xte_plan_max_m": _finite_max(xte_plan),
        "peak_jerk_mps3": _finite_max(np.abs(col("jerk_mps3"))),
        "peak_steer_rate_degps": (
            None if (m := _finite_max(np.abs(col("steer_rate_radps")))) is None else math.degrees(m)
        ),
        "act_ms_median": _pct(col("act_ms"), 50),
        "act_ms_p95": _pct(col("act_ms"), 95),
        "plan_ms_median": _pct(col("plan_ms"), 50),
        "plan_ms_p95": _pct(col("plan_ms"), 95),
        "control_ms_median": _pct(col("control_ms"), 50),
        "control_ms_p95": _pct(col("control_ms"), 95),
        "safety_cost": float(np.nansum(col("cost"))),
        "min_ttc_s": (float(ttc.min()) if np.isfinite(ttc).any() else None),
        "time_in_zone_s": float(np.sum(ep.in_zone(g_long)) * dt),
        "near_misses": near_misses,
        "stalled_time_s": float(np.sum(ep.standing()) * dt),
    }
