"""Typed values shared by every planner: the vehicle's geometry, its state, a path, a perceived object.

Frames: world frame (x along the crop beds, y across them, heading counter-clockwise from +x).
The cart's reference point is the rear-axle centre (paper section 3.1). SI units throughout.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from planners.validation import _is_real, check_fields


class PlanningError(RuntimeError):
    """A planner could not produce a result; the message names the reason."""


@dataclass(frozen=True)
class VehicleGeometry:
    """What the planners know of the cart. Defaults: Table 5 of the paper plus SPEC.md assumptions."""

    length_m: float = 1.20  # Table 5
    width_m: float = 0.85  # Table 5
    wheelbase_m: float = 0.79  # Table 5
    rear_overhang_m: float = 0.205  # assumption: axles centred in the body
    max_steer_rad: float = math.radians(35.0)  # assumption (turning radius 1.13 m)
    max_steer_rate_radps: float = math.radians(60.0)  # assumption
    max_accel_mps2: float = 0.5  # Table 4
    service_brake_mps2: float = 1.0  # assumption (ours)
    emergency_brake_mps2: float = 2.5  # assumption

    def __post_init__(self) -> None:
        # real, finite numbers (numpy scalars kept as the Python number, bools refused); every size,
        # rate and acceleration > 0 (a trial: a negative emergency brake and a zero acceleration were
        # taken), the overhang >= 0
        check_fields(self, positive=("length_m", "width_m", "wheelbase_m", "max_steer_rad", "max_steer_rate_radps",
                                     "max_accel_mps2", "service_brake_mps2", "emergency_brake_mps2"))
        if not self.max_steer_rad < 0.5 * math.pi:
            # tan() of a lock at or past 90 deg: a turning radius of 0 or below (a trial: 100 deg gave
            # "turning radius -0.14 m", 90 deg a curvature limit of 2e16 /m)
            raise ValueError(f"invalid VehicleGeometry: max_steer_rad={self.max_steer_rad!r} "
                             f"({math.degrees(self.max_steer_rad):g} deg) must be in (0, pi/2) rad, a steering "
                             "lock between 0 and 90 deg exclusive")
        if self.rear_overhang_m + self.wheelbase_m > self.length_m:
            raise ValueError(
                "VehicleGeometry: rear_overhang_m + wheelbase_m must fit inside length_m "
                f"({self.rear_overhang_m} + {self.wheelbase_m} > {self.length_m})"
            )

    @property
    def min_turn_radius_m(self) -> float:
        """Turning radius of the rear-axle centre at full lock."""
        return self.wheelbase_m / math.tan(self.max_steer_rad)

    @property
    def max_curvature_per_m(self) -> float:
        return math.tan(self.max_steer_rad) / self.wheelbase_m

    @property
    def front_overhang_m(self) -> float:
        """Distance from the front axle to the front bumper."""
        return self.length_m - self.rear_overhang_m - self.wheelbase_m

    @property
    def front_from_rear_axle_m(self) -> float:
        """Distance from the rear-axle centre (the reference point) to the front bumper."""
        return self.length_m - self.rear_overhang_m

    @property
    def half_width_m(self) -> float:
        return 0.5 * self.width_m

    def footprint_circles(self, n: int = 3) -> tuple[np.ndarray, float]:
        """Cover the body with ``n`` equal circles along its axis (paper Fig 8).

        Returns the circle centres as offsets along the heading from the rear axle (m) and the
        common radius (m), chosen so the union of circles covers the whole rectangle.
        """
        if n < 1:
            raise ValueError(f"footprint_circles needs n >= 1, got {n}")
        seg = self.length_m / n
        offsets = -self.rear_overhang_m + seg * (np.arange(n) + 0.5)
        radius = math.hypot(0.5 * seg, 0.5 * self.width_m)
        return offsets, radius


@dataclass(frozen=True)
class CartState:
    """The cart's state at its rear-axle centre, world frame."""

    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float = 0.0
    steer_rad: float = 0.0  # front-wheel angle
    accel_mps2: float = 0.0

    def curvature_per_m(self, wheelbase_m: float) -> float:
        return math.tan(self.steer_rad) / wheelbase_m

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m])


#: (ours) a perceived object's extent below this (m) is taken as this much in the planners' geometry
#: (its circles, :func:`planners.speed.object_circles`, and its footprint in the stack): a point
#: (0 x 0, or ``radius_m=0``) is a disc of half this radius, a thin object (L x 0) a row of such
#: discs, so the corridor test and the collision check see it and the margins are kept from it
#: (a trial: a 0 x 0 object met no corridor, and the cart stopped 0.5 m short of it, not 1.2 m)
MIN_OBJECT_EXTENT_M = 0.01

#: PerceivedObject's number fields (each a finite real number)
_OBJECT_NUMBERS = ("x_m", "y_m", "vx_mps", "vy_mps", "heading_rad", "length_m", "width_m")
_BOOL = (bool, np.bool_)

#: a Python or numpy real scalar, not a bool: planners.validation's own test (the planners' one)
is_real_number = _is_real


@dataclass(frozen=True)
class PerceivedObject:
    """One tracked object as perception reports it (world frame); never an actor's script.

    ``length_m`` is the extent along ``heading_rad``, ``width_m`` across it; a person is reported
    as a square of side 2 * radius with ``radius_m`` set. Sizes are >= 0: 0 is a point (or, with
    the other size > 0, a thin object), which the planners take as :data:`MIN_OBJECT_EXTENT_M`
    across (ours); a negative or non-finite number is refused at construction, naming the field.
    """

    x_m: float
    y_m: float
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    heading_rad: float = 0.0
    length_m: float = 0.6
    width_m: float = 0.6
    kind: str = "person"  # "person" | "agv" | "clutter" | "unknown"
    track_id: int = -1
    radius_m: float | None = None

    def __post_init__(self) -> None:
        # (ours) a trial: sizes of -1 x -1 and 1 x -1 were taken, and the stack drove into the object.
        # Built each control cycle for each object: the common case (Python floats, finite, sizes >= 0,
        # a str kind, an int track) is one test; anything else is looked at field by field
        x, y, vx, vy, h, le, w, r = (self.x_m, self.y_m, self.vx_mps, self.vy_mps, self.heading_rad, self.length_m,
                                     self.width_m, self.radius_m)
        if (type(x) is float and type(y) is float and type(vx) is float and type(vy) is float and type(h) is float
                and type(le) is float and type(w) is float and math.isfinite(x + y + vx + vy + h + le + w)
                and le >= 0.0 and w >= 0.0 and type(self.kind) is str and type(self.track_id) is int
                and (r is None or (type(r) is float and math.isfinite(r) and r >= 0.0))):
            return
        problems = []
        for name in _OBJECT_NUMBERS:
            v = getattr(self, name)
            if not is_real_number(v):
                problems.append(f"{name}={v!r} must be a real number, got {type(v).__name__}")
            elif not math.isfinite(v):
                problems.append(f"{name}={v!r} must be finite")
            elif name in ("length_m", "width_m") and v < 0:
                problems.append(f"{name}={v!r} must be >= 0 (0: a point or a thin object)")
        if r is not None and not (is_real_number(r) and math.isfinite(r) and r >= 0):
            problems.append(f"radius_m={r!r} must be None or a finite number >= 0 (0: a point)")
        if not isinstance(self.kind, str):
            problems.append(f"kind={self.kind!r} must be a string (person, agv, clutter, unknown)")
        if not (isinstance(self.track_id, int | np.integer) and not isinstance(self.track_id, _BOOL)):
            problems.append(f"track_id={self.track_id!r} must be a whole number (-1: untracked)")
        if problems:
            raise ValueError("invalid PerceivedObject: " + "; ".join(problems))

    @property
    def bounding_radius_m(self) -> float:
        if self.radius_m is not None:
            return self.radius_m
        return 0.5 * math.hypot(self.length_m, self.width_m)

    @classmethod
    def from_dict(cls, d: dict) -> PerceivedObject:
        """Build from one entry of the env's ``info["perception"]`` list (plain data): ``x_m`` and
        ``y_m`` are required, the rest default. A missing key, a value that is not a number or a
        field :class:`PerceivedObject` refuses is an error naming the key and the entry."""
        try:
            g = d.get
            r = g("radius_m")
            return cls(
                x_m=float(d["x_m"]),
                y_m=float(d["y_m"]),
                vx_mps=float(g("vx_mps", 0.0)),
                vy_mps=float(g("vy_mps", 0.0)),
                heading_rad=float(g("heading_rad", 0.0)),
                length_m=float(g("length_m", 0.6)),
                width_m=float(g("width_m", 0.6)),
                kind=str(g("kind", "unknown")),
                track_id=int(g("track_id", -1)),
                radius_m=None if r is None else float(r),
            )
        except Exception as e:  # what went wrong, named (ours: a missing x_m was a bare KeyError: 'x_m')
            raise _entry_error(d, e) from None


def _entry_error(d, e: Exception) -> Exception:
    """The error for a perception entry :meth:`PerceivedObject.from_dict` could not build from: the
    entry is no dict, lacks x_m or y_m, holds a value that is not a number (its key named), or
    holds one PerceivedObject refuses (its message); each names the entry."""
    if not isinstance(d, Mapping):
        return TypeError(f"a perception entry must be a dict of PerceivedObject fields, got {type(d).__name__}: {d!r}")
    missing = [k for k in ("x_m", "y_m") if k not in d]
    if missing:
        return KeyError(f"perception entry {d!r} has no {' or '.join(map(repr, missing))}: a perceived object "
                        "needs its position x_m and y_m (m, world frame)")
    for key, convert in (*((k, float) for k in _OBJECT_NUMBERS), ("radius_m", float), ("track_id", int)):
        v = d.get(key)
        if v is None:
            continue
        try:
            convert(v)
        except (TypeError, ValueError):
            what = "a whole number" if convert is int else "a number"
            return ValueError(f"{key}={v!r} is not {what} (perception entry {d!r})")
    return type(e)(f"{e} (perception entry {d!r})")


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class Path:
    """A planar path sampled at points: positions, heading, curvature and arc length (world frame).

    All arrays have the same length N >= 2; ``s_m`` starts at 0 and is non-decreasing.
    """

    x_m: np.ndarray
    y_m: np.ndarray
    heading_rad: np.ndarray
    curvature_per_m: np.ndarray
    s_m: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        arrays = [self.x_m, self.y_m, self.heading_rad, self.curvature_per_m, self.s_m]
        n = len(self.x_m)
        if n < 2 or any(len(a) != n for a in arrays):
            raise ValueError(f"Path needs >= 2 samples in arrays of equal length, got {[len(a) for a in arrays]}")
        if not _all_finite(*(np.ascontiguousarray(a, dtype=float).reshape(-1) for a in arrays)):
            raise ValueError("Path contains non-finite values")

    @classmethod
    def from_xy(cls, xy: np.ndarray) -> Path:
        """Heading and curvature from finite differences of a polyline (duplicates removed):
        each vertex's heading is the mean of its two segments' directions, its curvature the
        turn between them over their mean length (the ends take their neighbour's). Compiled
        (:func:`_from_xy_kernel`, ours: numpy's arithmetic element by element)."""
        xy = np.asarray(xy, dtype=float)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"Path.from_xy expects an (N, 2) array, got shape {xy.shape}")
        x, y, heading, curvature, s = _from_xy_kernel(np.ascontiguousarray(xy))
        if len(x) < 2:
            raise ValueError("Path.from_xy needs at least two distinct points")
        return cls(x, y, heading, curvature, s)

    @property
    def xy(self) -> np.ndarray:
        return np.column_stack([self.x_m, self.y_m])

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1])

    def __len__(self) -> int:
        return len(self.x_m)

    def resample(self, ds_m: float) -> Path:
        """Linear resampling at (about) ``ds_m`` spacing; heading unwrapped before interpolation."""
        if ds_m <= 0:
            raise ValueError(f"resample spacing must be > 0, got {ds_m}")
        n = max(2, int(math.ceil(self.length_m / ds_m)) + 1)
        s = np.linspace(0.0, self.length_m, n)
        return Path(
            np.interp(s, self.s_m, self.x_m),
            np.interp(s, self.s_m, self.y_m),
            _wrap(np.interp(s, self.s_m, np.unwrap(self.heading_rad))),
            np.interp(s, self.s_m, self.curvature_per_m),
            s,
        )

    def total_turning_deg(self) -> float:
        """Sum of absolute heading changes along the path, in degrees (Table 2's turning angle)."""
        return float(np.degrees(np.sum(np.abs(_wrap(np.diff(self.heading_rad))))))


@njit(cache=True)
def _all_finite(a, b, c, d, e):  # pragma: no cover - compiled
    """Whether the five arrays hold finite numbers only (ours: one pass, no temporaries)."""
    for arr in (a, b, c, d, e):
        for v in arr:
            if not math.isfinite(v):
                return False
    return True


@njit(cache=True)
def _from_xy_kernel(xy):  # pragma: no cover - compiled
    """:meth:`Path.from_xy`'s arrays (x, y, heading, curvature, s), as its numpy statement
    computed them: repeated points (within 1e-9 m) dropped, ``s`` the running sum of the segment
    lengths, vertex headings ``h[k-1] + turn / 2`` and curvature ``turn / mean length`` with
    ``turn`` wrapped to [-pi, pi), the headings wrapped. Fewer than two points: short arrays."""
    n = xy.shape[0]
    keep = np.empty(n, dtype=np.bool_)
    m = 0
    for k in range(n):
        keep[k] = k == 0 or math.hypot(xy[k, 0] - xy[k - 1, 0], xy[k, 1] - xy[k - 1, 1]) > 1e-9
        m += keep[k]
    x = np.empty(m)
    y = np.empty(m)
    q = 0
    for k in range(n):
        if keep[k]:
            x[q] = xy[k, 0]
            y[q] = xy[k, 1]
            q += 1
    heading = np.empty(m)
    curvature = np.zeros(m)
    s = np.zeros(m)
    if m < 2:
        return x, y, heading, curvature, s
    seg = np.empty(m - 1)
    seg_h = np.empty(m - 1)
    for k in range(m - 1):
        dx = x[k + 1] - x[k]
        dy = y[k + 1] - y[k]
        seg[k] = math.hypot(dx, dy)
        seg_h[k] = math.atan2(dy, dx)
        s[k + 1] = s[k] + seg[k]
    heading[: m - 1] = seg_h
    heading[m - 1] = seg_h[m - 2]
    if m > 2:
        for k in range(1, m - 1):
            turn = (seg_h[k] - seg_h[k - 1] + np.pi) % (2.0 * np.pi) - np.pi
            heading[k] = seg_h[k - 1] + 0.5 * turn
            curvature[k] = turn / (0.5 * (seg[k - 1] + seg[k]))
        curvature[0] = curvature[1]
        curvature[m - 1] = curvature[m - 2]
    for k in range(m):
        heading[k] = (heading[k] + np.pi) % (2.0 * np.pi) - np.pi
    return x, y, heading, curvature, s
