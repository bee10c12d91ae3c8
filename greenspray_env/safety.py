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

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from greenspray_env.geometry import actor_gaps, polygon_segments_gap
from greenspray_env.route import Route
from greenspray_env.validation import check_fields

INF = float("inf")
LONG_GAP_WINDOW = 120  # route samples either side of the cart's own searched for an actor's projection


@dataclass(frozen=True)
class SafetyConfig:
    """Thresholds (SPEC.md; the paper's values) and the choices marked ours."""

    safety_distance_m: float = 2.0  # Ds, the deceleration trigger (Table 4)
    stop_margin_m: float = 1.2  # section 6
    following_gap_m: float = 1.0  # sections 5.3, 5.6
    prediction_horizon_s: float = 3.0  # ours: how far ahead a crossing object counts
    cost_gap_m: float = 1.0  # ours: cost = 1 when a moving cart is closer than this to an actor
    standstill_mps: float = 0.05  # ours: at or below this speed the cart stands (no cost; the criteria's standstill)
    static_search_m: float = 3.0  # ours: static edges farther than this are not examined

    def __post_init__(self) -> None:
        check_fields(self, positive=("safety_distance_m", "stop_margin_m", "following_gap_m", "static_search_m"))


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
    """Gap along the route from the front bumper (at arc length ``s_front``) to an object.

    The readable form of what :func:`greenspray_env.geometry.actor_gaps` computes for every actor
    at once each step; the test suite checks that the two agree."""
    i, s_o, lat = route.project(obj_x, obj_y, hint=hint, window=LONG_GAP_WINDOW, clamp=False)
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

    def __init__(
        self,
        cfg: SafetyConfig,
        static_segments: np.ndarray,
        static_kinds: list[str],
        actor_kinds: Sequence[str] = (),
        track_ids: Sequence[int] = (),
    ) -> None:
        self.cfg = cfg
        self._segs = np.ascontiguousarray(static_segments, dtype=float)
        self._groups = np.array([0 if k == "bed" else 1 for k in static_kinds], dtype=np.int64)
        self._is_agv = [k == "agv" for k in actor_kinds]
        self._track_ids = list(track_ids) if track_ids else list(range(len(actor_kinds)))

    def with_config(self, cfg: SafetyConfig) -> SafetyMonitor:
        """This monitor (its static geometry and actors) on another config."""
        other = copy.copy(self)
        other.cfg = cfg
        return other

    def figures(
        self,
        cart_corners: np.ndarray,
        front_m: float,
        half_w: float,
        actors: np.ndarray,
        route: Route,
        route_index: int,
        s_cart: float,
    ) -> dict:
        """The figures of one step; ``actors`` is the world's actor table (``actors.A_*``), in the
        order of the ``actor_kinds`` the monitor was built with."""
        cfg = self.cfg
        bed, other = polygon_segments_gap(cart_corners, self._segs, self._groups, 2, cfg.static_search_m)
        gap_p = gap_a = long_p = long_a = best = INF
        nearest = -1
        if self._is_agv:
            gaps = actor_gaps(
                cart_corners, actors, route.xy, route.heading_rad, route.s_m, route_index, LONG_GAP_WINDOW,
                s_cart + front_m, half_w, cfg.prediction_horizon_s,
            ).tolist()
            for (gap, lg), is_agv, track in zip(gaps, self._is_agv, self._track_ids, strict=True):
                if is_agv:
                    gap_a, long_a = min(gap_a, gap), min(long_a, lg)
                else:
                    gap_p, long_p = min(gap_p, gap), min(long_p, lg)
                if lg < best:
                    best, nearest = lg, track
        return {
            "gap_person_m": gap_p,
            "gap_agv_m": gap_a,
            "gap_crops_m": float(bed),
            "gap_static_m": float(min(bed, other)),
            "long_gap_m": best,
            "long_gap_person_m": long_p,
            "long_gap_agv_m": long_a,
            "nearest_track_id": nearest,
        }
