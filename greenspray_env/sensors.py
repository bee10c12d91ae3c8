"""Sensing: a 2-D lidar and a perception list of tracked objects in range.

Lidar (defaults ours): ``n_beams`` beams evenly over ``fov_deg`` from a mount on the cart's axis,
ranges to the first hit among every static edge, wall, person and AGV, capped at ``max_range_m``.
Computed by one compiled ray cast over beams x (nearby static edges, people's discs, AGVs' boxes),
``geometry.scene_cast`` on the world's actor table, rather than one pymunk query per beam; the
test suite checks the two agree. Optional Gaussian range noise is drawn
from the env's generator.

Perception: every actor whose footprint comes within ``perception_range_m`` of the mount, as
plain dicts (pose, velocity, footprint, class, track id): what a tracker would give, not the
actors' scripts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from greenspray_env.actors import Actor
from greenspray_env.geometry import scene_cast
from greenspray_env.validation import check_fields


@dataclass(frozen=True)
class SensorConfig:
    n_beams: int = 64
    max_range_m: float = 8.0
    fov_deg: float = 360.0
    mount_x_m: float = 0.395  # along the heading from the rear axle: the body centre (ours)
    range_noise_std_m: float = 0.0
    perception_range_m: float = 8.0

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=("max_range_m", "perception_range_m"),
            signed=("mount_x_m",),
            counts=("n_beams",),
            ranges={"fov_deg": (1e-6, 360.0)},
        )

    def beam_angles(self) -> np.ndarray:
        """Beam angles in the cart frame (rad), counter-clockwise from straight ahead."""
        fov = math.radians(self.fov_deg)
        if self.fov_deg >= 360.0:
            return -math.pi + fov * np.arange(self.n_beams) / self.n_beams
        if self.n_beams == 1:
            return np.zeros(1)
        return np.linspace(-0.5 * fov, 0.5 * fov, self.n_beams)


class Lidar:
    def __init__(self, cfg: SensorConfig, static_segments: np.ndarray) -> None:
        self.cfg = cfg
        self._angles = cfg.beam_angles()
        self._static = np.ascontiguousarray(static_segments, dtype=float)

    def with_config(self, cfg: SensorConfig) -> Lidar:
        """A lidar on the same static segments with another config."""
        return Lidar(cfg, self._static)

    def mount(self, x: float, y: float, heading: float) -> tuple[float, float]:
        m = self.cfg.mount_x_m
        return x + m * math.cos(heading), y + m * math.sin(heading)

    def scan(
        self, x: float, y: float, heading: float, actors: np.ndarray, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """Ranges (n_beams,) in metres from the mount on a cart at rear-axle pose (x, y, heading);
        ``actors`` is the world's actor table (``greenspray_env.actors.actor_table``)."""
        ox, oy = self.mount(x, y, heading)
        r = self.cfg.max_range_m
        ranges = scene_cast(ox, oy, self._angles + heading, r, self._static, actors)
        if self.cfg.range_noise_std_m > 0 and rng is not None:
            ranges = np.clip(ranges + rng.normal(0.0, self.cfg.range_noise_std_m, ranges.shape), 0.0, r)
        return ranges


def perceive(cfg: SensorConfig, mount_xy: tuple[float, float], actors: list[Actor]) -> list[dict]:
    """Tracked objects whose footprint is within range of the mount (plain dicts, world frame)."""
    ox, oy = mount_xy
    out = []
    for a in actors:
        if math.hypot(a.x - ox, a.y - oy) - a.spec.bounding_radius_m <= cfg.perception_range_m:
            out.append(a.as_perceived())
    return out
