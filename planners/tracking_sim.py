"""A small closed-loop kinematic-bicycle simulator for path-tracking controllers, and test paths.

This is a bench for :mod:`planners.control` (its tests and ``benchmarks/tracking.py``), not the
environment. The model is the paper's kinematic cart at the rear axle (Eq. 8, Eq. 10, Eq. 21):
``x' = v cos(phi)``, ``y' = v sin(phi)``, ``phi' = v tan(delta) / L``. Readings (ours): the
controller is called at a fixed control period and its front-wheel angle command is held in
between; the wheel angle moves towards the (angle-clipped) command at no more than the steering
rate limit, integrated in fixed substeps, each substep an exact arc at its wheel angle. Speed is
set directly from a profile of the reference's arc length (this bench is about lateral control;
longitudinal dynamics are the env's business). The lateral error is the signed distance of the
rear axle to the reference polyline (left positive), by a full projection each step.

The path builders give the shapes the tests and the Fig 10 benchmark use (all ours): straight
lines, arcs, a quintic lane change, and a headland U-turn between adjacent aisles whose curvature
ramps linearly in and out (a curvature-continuous turn the cart can follow within its steering
rate at cruise speed).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from planners.control import PathTracker
from planners.types import CartState, Path, VehicleGeometry, is_real_number
from planners.validation import check_fields

__all__ = [
    "SimConfig",
    "TrackingResult",
    "aisle_route_path",
    "arc_path",
    "lane_change_path",
    "lateral_error_m",
    "simulate",
    "straight_path",
    "u_turn_path",
]


@dataclass(frozen=True)
class SimConfig:
    """Bench settings (all ours)."""

    control_period_s: float = 0.1  # 10 Hz control, as in the env
    substeps: int = 5  # 50 Hz integration, as the env's physics
    max_time_s: float | None = None  # default: twice the path's length at the start speed + 10 s
    end_tolerance_m: float = 0.02  # stop when the projection is this close to the path's end (< 0: drive past it)

    def __post_init__(self) -> None:
        # real, finite numbers; a period, a time limit > 0 (a trial: max_time_s=-5 was taken), whole
        # substeps >= 1; the end tolerance of any sign
        check_fields(self, positive=("control_period_s", "max_time_s"), counts=("substeps",),
                     signed=("end_tolerance_m",))


@dataclass(frozen=True)
class TrackingResult:
    """One closed-loop run, sampled at each control step (arrays of equal length)."""

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    heading_rad: np.ndarray
    speed_mps: np.ndarray
    steer_rad: np.ndarray  # wheel angle when the controller was called
    steer_cmd_rad: np.ndarray  # the controller's output
    lateral_error_m: np.ndarray  # signed, rear axle, left of the path positive
    compute_time_s: np.ndarray  # wall time of each steer() call
    reached_end: bool

    @property
    def max_abs_lateral_error_m(self) -> float:
        return float(np.max(np.abs(self.lateral_error_m)))

    @property
    def rms_lateral_error_m(self) -> float:
        return float(np.sqrt(np.mean(self.lateral_error_m**2)))

    @property
    def peak_steer_rad(self) -> float:
        return float(np.max(np.abs(self.steer_cmd_rad)))

    def peak_steer_rate_radps(self, dt_s: float) -> float:
        """Largest change of the command between control steps, over the period."""
        if len(self.steer_cmd_rad) < 2:
            return 0.0
        return float(np.max(np.abs(np.diff(self.steer_cmd_rad))) / dt_s)

    @property
    def median_compute_time_s(self) -> float:
        return float(np.median(self.compute_time_s))


def lateral_error_m(path_xy: np.ndarray, x: float, y: float) -> tuple[float, float]:
    """Signed distance (left positive) from (x, y) to a polyline, and the arc length there."""
    p0 = path_xy[:-1]
    d = path_xy[1:] - p0
    l2 = np.einsum("ij,ij->i", d, d)
    l2 = np.where(l2 > 0, l2, 1.0)
    rel = np.array([x, y]) - p0
    t = np.clip(np.einsum("ij,ij->i", rel, d) / l2, 0.0, 1.0)
    foot = p0 + t[:, None] * d
    off = np.array([x, y]) - foot
    dist2 = np.einsum("ij,ij->i", off, off)
    k = int(np.argmin(dist2))
    cross = d[k, 0] * off[k, 1] - d[k, 1] * off[k, 0]
    seg = np.sqrt(l2)
    s = float(np.sum(seg[:k]) + t[k] * seg[k])
    if (k == len(d) - 1 and t[k] >= 1.0) or (k == 0 and t[k] <= 0.0):
        # before the start or past the end: the offset across the path's extension
        s += float(np.dot(rel[k] - t[k] * d[k], d[k]) / seg[k])
        return float(d[k, 0] * rel[k, 1] - d[k, 1] * rel[k, 0]) / seg[k], s
    return math.copysign(math.sqrt(dist2[k]), cross) if cross != 0 else 0.0, s


def simulate(
    controller: PathTracker,
    path: Path,
    start: CartState,
    speed_mps: float | Callable[[float], float],
    geometry: VehicleGeometry | None = None,
    config: SimConfig | None = None,
    path_for_step: Callable[[int, CartState], Path] | None = None,
) -> TrackingResult:
    """Drive ``controller`` along ``path`` from ``start`` until the path's end or the time limit.

    ``speed_mps`` is a constant (m/s, finite and > 0) or a function of the reference arc length at
    the cart (finite and >= 0 everywhere, > 0 at the start: the default time limit is set by it).
    ``path_for_step(step, state)``, if given, supplies the path handed to the controller each step
    (for example a fresh local window, as the stack does); errors are still measured on ``path``.
    Bad arguments are a ``ValueError`` naming them (ours: a speed of 0 used to run the 200,000
    steps of its time limit, NaN failed with "cannot convert float NaN to integer").
    """
    g = geometry or VehicleGeometry()
    c = config or SimConfig()
    if not callable(speed_mps) and not _as_speed(speed_mps) > 0:
        raise ValueError(f"simulate: speed_mps={speed_mps!r} must be a finite speed > 0 (m/s) or a function "
                         "of the arc length")
    bad = [f"start.{k}={getattr(start, k)!r}" for k in ("x_m", "y_m", "heading_rad", "steer_rad")
           if not (is_real_number(getattr(start, k)) and math.isfinite(getattr(start, k)))]
    if bad:
        raise ValueError(f"simulate: the start state must hold finite numbers: {', '.join(bad)}")
    speed_fn: Callable[[float], float] = (
        speed_mps if callable(speed_mps) else (lambda _s, v=float(speed_mps): v)
    )
    xy = path.xy
    length = path.length_m
    x, y, h, d = start.x_m, start.y_m, start.heading_rad, start.steer_rad
    _, s_now = lateral_error_m(xy, x, y)
    v_start = _speed_at(speed_fn, s_now)
    if not v_start > 0:
        raise ValueError(f"simulate: speed_mps at the start (s = {s_now:.2f} m) is {v_start!r}; it must be > 0")
    v0 = max(abs(v_start), 1e-3)
    max_time = c.max_time_s if c.max_time_s is not None else 2.0 * length / v0 + 10.0
    n_max = int(math.ceil(max_time / c.control_period_s))
    dt = c.control_period_s / c.substeps
    rate_step = g.max_steer_rate_radps * dt
    dmax = g.max_steer_rad
    wb = g.wheelbase_m
    rec: dict[str, list[float]] = {k: [] for k in ("t", "x", "y", "h", "v", "d", "cmd", "e", "ct")}
    reached = False
    controller.reset()
    for step in range(n_max + 1):
        e, s_now = lateral_error_m(xy, x, y)
        v = _speed_at(speed_fn, s_now)
        state = CartState(x, y, h, v, d)
        ref = path if path_for_step is None else path_for_step(step, state)
        t0 = time.perf_counter_ns()
        cmd = controller.steer(state, ref)
        t1 = time.perf_counter_ns()
        for key, val in zip(rec, (step * c.control_period_s, x, y, h, v, d, cmd, e,
                                  (t1 - t0) * 1e-9), strict=True):
            rec[key].append(val)
        if s_now >= length - c.end_tolerance_m:
            reached = True
            break
        target = min(max(cmd, -dmax), dmax)
        for _ in range(c.substeps):
            d += min(max(target - d, -rate_step), rate_step)
            k = math.tan(d) / wb
            dth = v * dt * k
            if abs(dth) < 1e-9:
                x += v * dt * math.cos(h)
                y += v * dt * math.sin(h)
            else:
                x += (math.sin(h + dth) - math.sin(h)) / k
                y += (math.cos(h) - math.cos(h + dth)) / k
            h += dth
        h = (h + math.pi) % (2.0 * math.pi) - math.pi
    a = {k: np.asarray(v_, dtype=float) for k, v_ in rec.items()}
    return TrackingResult(a["t"], a["x"], a["y"], a["h"], a["v"], a["d"], a["cmd"], a["e"],
                          a["ct"], reached)


def _speed_at(speed_fn: Callable[[float], float], s_m: float) -> float:
    """The speed profile at arc length ``s_m``: a finite number >= 0, else a ``ValueError`` naming it."""
    v = speed_fn(s_m)
    if type(v) is float and 0.0 <= v < math.inf:  # the common case, at each step
        return v
    f = _as_speed(v)
    if not f >= 0:
        raise ValueError(f"simulate: speed_mps({s_m:.2f}) gave {v!r}; the speed must be a finite number >= 0 (m/s)")
    return f


def _as_speed(v) -> float:
    """``float(v)`` for a finite real number (a numpy scalar or 0-d array too), else NaN (no bools or strings)."""
    if isinstance(v, bool | np.bool_ | str | bytes):
        return math.nan
    try:
        f = float(v)
    except (TypeError, ValueError):
        return math.nan
    return f if math.isfinite(f) else math.nan


# --------------------------------------------------------------------------- test paths


def _from_knots(x0: float, y0: float, h0: float, knots_s: list[float], knots_k: list[float],
                s: np.ndarray) -> Path:
    """A path whose curvature is piecewise linear between knots, sampled at arc lengths ``s``.

    Integrated on a fine grid holding every knot, then sampled, so it is exact to ~1e-6 m.
    """
    fine = np.union1d(np.linspace(s[0], s[-1], 20 * len(s)), np.clip(knots_s, s[0], s[-1]))
    f = _from_curvature(x0, y0, h0, fine, np.interp(fine, knots_s, knots_k), wrap=False)
    heading = np.interp(s, fine, f.heading_rad)
    return Path(np.interp(s, fine, f.x_m), np.interp(s, fine, f.y_m),
                (heading + np.pi) % (2.0 * np.pi) - np.pi, np.interp(s, knots_s, knots_k),
                s - s[0])


def _from_curvature(
    x0: float, y0: float, h0: float, s: np.ndarray, kappa: np.ndarray, wrap: bool = True
) -> Path:
    """Integrate heading and position from a curvature profile sampled at arc lengths ``s``."""
    ds = np.diff(s)
    heading = h0 + np.r_[0.0, np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * ds)]
    mid = heading[:-1] + 0.5 * np.diff(heading)
    # chord of each small arc: length ds * sinc(dtheta / 2), along the mid heading
    chord = ds * np.sinc(np.diff(heading) / (2.0 * np.pi))
    x = x0 + np.r_[0.0, np.cumsum(chord * np.cos(mid))]
    y = y0 + np.r_[0.0, np.cumsum(chord * np.sin(mid))]
    if wrap:
        heading = (heading + np.pi) % (2.0 * np.pi) - np.pi
    return Path(x, y, heading, kappa.astype(float), s - s[0])


def straight_path(length_m: float = 20.0, ds_m: float = 0.1, heading_rad: float = 0.0,
                  x0_m: float = 0.0, y0_m: float = 0.0) -> Path:
    s = np.linspace(0.0, length_m, max(2, int(round(length_m / ds_m)) + 1))
    return _from_curvature(x0_m, y0_m, heading_rad, s, np.zeros_like(s))


def arc_path(radius_m: float, angle_rad: float, ds_m: float = 0.1, lead_in_m: float = 0.0,
             left: bool = True) -> Path:
    """A constant-radius arc from the origin heading +x, after an optional straight lead-in."""
    length = lead_in_m + radius_m * angle_rad
    s = np.linspace(0.0, length, max(2, int(round(length / ds_m)) + 1))
    kr = (1.0 if left else -1.0) / radius_m
    if lead_in_m <= 0.0:
        return _from_knots(0.0, 0.0, 0.0, [0.0, length], [kr, kr], s)
    knots = [0.0, lead_in_m, lead_in_m + 1e-9, length]
    return _from_knots(0.0, 0.0, 0.0, knots, [0.0, 0.0, kr, kr], s)


def lane_change_path(offset_m: float = 1.0, change_length_m: float = 4.0, lead_in_m: float = 3.0,
                     lead_out_m: float = 6.0, ds_m: float = 0.1) -> Path:
    """A quintic (minimum-jerk) lane change of ``offset_m`` over ``change_length_m`` along x."""
    total = lead_in_m + change_length_m + lead_out_m
    x = np.linspace(0.0, total, int(round(total / (0.25 * ds_m))) + 1)
    tau = np.clip((x - lead_in_m) / change_length_m, 0.0, 1.0)
    y = offset_m * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    dy = offset_m * (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / change_length_m
    ddy = offset_m * (60 * tau - 180 * tau**2 + 120 * tau**3) / change_length_m**2
    heading = np.arctan(dy)
    kappa = ddy / (1.0 + dy * dy) ** 1.5
    s = np.r_[0.0, np.cumsum(np.hypot(np.diff(x), np.diff(y)))]
    fine = Path(x, y, heading, kappa, s)
    n = max(2, int(round(fine.length_m / ds_m)) + 1)
    si = np.linspace(0.0, fine.length_m, n)
    return Path(np.interp(si, s, x), np.interp(si, s, y), np.interp(si, s, heading),
                np.interp(si, s, kappa), si)


def _u_turn_profile(spacing_m: float, ramp_m: float) -> float:
    """Peak curvature of a ramp-hold-ramp turn through pi whose ends are ``spacing_m`` apart."""

    def lateral(kp: float) -> float:
        hold = math.pi / kp - ramp_m
        s = np.linspace(0.0, 2 * ramp_m + hold, 200)
        knots = [0.0, ramp_m, ramp_m + hold, 2 * ramp_m + hold]
        return float(_from_knots(0.0, 0.0, 0.0, knots, [0.0, kp, kp, 0.0], s).y_m[-1])

    lo, hi = 1e-3, math.pi / ramp_m  # hold >= 0 needs kp <= pi / ramp
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if lateral(mid) > spacing_m:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def u_turn_path(spacing_m: float = 2.6, ramp_m: float = 0.8, lead_in_m: float = 3.0,
                lead_out_m: float = 3.0, ds_m: float = 0.1, x_turn_m: float = 0.0,
                y0_m: float = 0.0) -> Path:
    """Up an aisle along +x, a left U-turn in the headland, back down the next aisle along -x.

    The turn starts at ``x_turn_m``; its curvature ramps over ``ramp_m`` to a peak chosen so the
    two aisle centre lines are ``spacing_m`` apart (2.6 m: 1.0 m beds and 1.6 m aisles).
    """
    kp = _u_turn_profile(spacing_m, ramp_m)
    hold = math.pi / kp - ramp_m
    total = lead_in_m + 2 * ramp_m + hold + lead_out_m
    s = np.linspace(0.0, total, max(2, int(round(total / ds_m)) + 1))
    a = lead_in_m
    knots = [0.0, a, a + ramp_m, a + ramp_m + hold, a + 2 * ramp_m + hold, total]
    return _from_knots(x_turn_m - lead_in_m, y0_m, 0.0, knots, [0.0, 0.0, kp, kp, 0.0, 0.0], s)


def aisle_route_path(aisle_length_m: float = 24.0, spacing_m: float = 2.6, ramp_m: float = 0.8,
                     ds_m: float = 0.1) -> Path:
    """Down one aisle (along +x), U-turn in the headland, back up the next aisle."""
    return u_turn_path(spacing_m, ramp_m, lead_in_m=aisle_length_m, lead_out_m=aisle_length_m,
                       ds_m=ds_m, x_turn_m=aisle_length_m)
