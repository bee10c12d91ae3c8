"""The per-step safety figures of SPEC.md ("Distances"): footprint gaps and longitudinal gaps.

* Footprint gap: the free-space distance between the cart's rectangle and an object's footprint
  (disc for a person, box for an AGV), or a static obstacle's polygon.
* Longitudinal gap: measured along the route from the cart's front bumper to the nearest point of
  an object that is in the corridor the cart's footprint sweeps along the route (half the cart's
  width either side), or is predicted at constant velocity to enter it within
  ``prediction_horizon_s`` (ours); for such a crossing object it is the distance along the route to
  where its footprint meets the corridor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from greenspray_env.actors import Actor
from greenspray_env.geometry import convex_circle_gap, convex_gap, polygon_segments_gap, rect_corners
from greenspray_env.route import Route

INF = float("inf")


@dataclass(frozen=True)
class SafetyConfig:
    """Thresholds (SPEC.md; the paper's values) and the choices marked ours."""

    safety_distance_m: float = 2.0  # Ds, the deceleration trigger (Table 4)
    stop_margin_m: float = 1.2  # section 6
    following_gap_m: float = 1.0  # sections 5.3, 5.6
    prediction_horizon_s: float = 3.0  # ours: how far ahead a crossing object counts
    cost_gap_m: float = 1.0  # ours: cost = 1 when a moving cart is closer than this to an actor
    cost_min_speed_mps: float = 0.05  # ours: a standing cart violates nothing
    static_search_m: float = 3.0  # ours: static edges farther than this are not examined


def longitudinal_gap(
    route: Route,
    s_front: float,
    obj_x: float,
    obj_y: float,
    vx: float,
    vy: float,
    half_along: float,
    half_across: float,
    corridor_half_w: float,
    horizon_s: float,
    hint: int,
) -> float:
    """Gap along the route from the front bumper (at arc length ``s_front``) to an object."""
    i, s_o, lat = route.project(obj_x, obj_y, hint=hint, window=120, clamp=False)
    if s_o - half_along > route.length_m:
        return INF  # wholly beyond the route's end: not in the cart's path
    h = route.heading_rad[i]
    c, s = math.cos(h), math.sin(h)
    v_s = c * vx + s * vy
    v_lat = -s * vx + c * vy
    outside = abs(lat) - half_across - corridor_half_w
    if outside <= 0.0:
        s_hit = s_o
    elif lat * v_lat < 0.0 and outside < abs(v_lat) * horizon_s:
        s_hit = s_o + v_s * outside / abs(v_lat)
    else:
        return INF
    if s_hit + half_along < s_front:
        return INF  # behind the front bumper
    return max(0.0, s_hit - half_along - s_front)


class SafetyMonitor:
    """Computes the safety figures each control step (cached static geometry)."""

    def __init__(self, cfg: SafetyConfig, static_segments: np.ndarray, static_kinds: list[str]) -> None:
        self.cfg = cfg
        self._segs = np.ascontiguousarray(static_segments, dtype=float)
        self._groups = np.array([0 if k == "bed" else 1 for k in static_kinds], dtype=np.int64)

    def figures(
        self,
        cart_corners: np.ndarray,
        cart_xy: tuple[float, float],
        heading: float,
        front_m: float,
        half_w: float,
        actors: list[Actor],
        route: Route,
        route_index: int,
        s_cart: float,
    ) -> dict:
        cfg = self.cfg
        bed, other = polygon_segments_gap(cart_corners, self._segs, self._groups, 2, cfg.static_search_m)
        out = {
            "gap_person_m": INF,
            "gap_agv_m": INF,
            "gap_crops_m": float(bed),
            "gap_static_m": float(min(bed, other)),
            "long_gap_m": INF,
            "long_gap_person_m": INF,
            "long_gap_agv_m": INF,
            "nearest_track_id": -1,
        }
        s_front = s_cart + front_m
        best = INF
        for a in actors:
            sp = a.spec
            if a.kind == "person":
                gap = convex_circle_gap(cart_corners, a.x, a.y, sp.radius_m)
                h_along = h_across = sp.radius_m
            else:
                box = rect_corners(a.x, a.y, a.heading, 0.5 * sp.length_m, 0.5 * sp.length_m, 0.5 * sp.width_m)
                gap = convex_gap(cart_corners, box)
                rel = a.heading - route.heading_rad[route_index]
                cr, sr = abs(math.cos(rel)), abs(math.sin(rel))
                h_along = 0.5 * (sp.length_m * cr + sp.width_m * sr)
                h_across = 0.5 * (sp.length_m * sr + sp.width_m * cr)
            key = "person" if a.kind == "person" else "agv"
            out[f"gap_{key}_m"] = min(out[f"gap_{key}_m"], gap)
            lg = longitudinal_gap(
                route, s_front, a.x, a.y, a.vx, a.vy, h_along, h_across, half_w, cfg.prediction_horizon_s, route_index
            )
            out[f"long_gap_{key}_m"] = min(out[f"long_gap_{key}_m"], lg)
            if lg < best:
                best = lg
                out["nearest_track_id"] = a.track_id
        out["long_gap_m"] = best
        return out
