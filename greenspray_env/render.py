"""Top-down rendering with pygame (imported lazily: ``pip install greenspray[render]``).

Metres live in the world; pixels only here. ``rgb_array`` draws on an off-screen surface and needs
no display; ``human`` opens a window.
"""

from __future__ import annotations

import math
import os

import numpy as np

from greenspray_env.geometry import rect_corners

COLOURS = {
    "floor": (232, 228, 218),
    "bed": (76, 145, 65),
    "pillar": (90, 90, 90),
    "clutter": (160, 110, 60),
    "wall": (40, 40, 40),
    "depot": (200, 200, 240),
    "route": (60, 90, 200),
    "cart": (220, 120, 20),
    "person": (200, 30, 30),
    "agv": (120, 40, 160),
    "lidar": (255, 170, 170),
    "overlay": (0, 160, 160),
}
OVERLAY_COLOURS = [(0, 160, 160), (230, 0, 180), (255, 200, 0), (0, 0, 0)]


class Renderer:
    def __init__(self, mode: str, fps: int, px_per_m: float = 30.0) -> None:
        try:
            import pygame
        except ImportError as e:  # pragma: no cover - depends on the install
            raise ImportError("rendering needs pygame: pip install 'greenspray[render]'") from e
        self.pg = pygame
        self.mode = mode
        self.fps = fps
        self.scale = px_per_m
        self.window = None
        self.clock = None
        if mode == "human":
            pygame.display.init()  # (not pygame.init(), which opens the audio too: noise on a headless machine)
        elif "SDL_VIDEODRIVER" not in os.environ:
            os.environ["SDL_VIDEODRIVER"] = "dummy"

    def _pt(self, x: float, y: float, h_px: int) -> tuple[int, int]:
        return int(round(x * self.scale)), int(round(h_px - y * self.scale))

    def _poly(self, surf, colour, pts, h_px, width=0):
        self.pg.draw.polygon(surf, colour, [self._pt(px, py, h_px) for px, py in pts], width)

    def draw(self, env) -> np.ndarray | None:
        pg = self.pg
        lay = env.layout
        w_px, h_px = int(math.ceil(lay.hall_length_m * self.scale)), int(math.ceil(lay.hall_width_m * self.scale))
        surf = pg.Surface((w_px, h_px))
        surf.fill(COLOURS["floor"])
        self._poly(surf, COLOURS["depot"], lay.depot.corners(), h_px)
        for kind, b in lay.obstacles():
            self._poly(surf, COLOURS[kind], b.corners(), h_px)
        pg.draw.rect(surf, COLOURS["wall"], surf.get_rect(), 3)
        route = env.route.xy
        pg.draw.lines(surf, COLOURS["route"], False, [self._pt(x, y, h_px) for x, y in route], 2)
        for i, (_, pts) in enumerate(sorted(env.overlay.items())):
            if len(pts) >= 2:
                pg.draw.lines(
                    surf, OVERLAY_COLOURS[i % len(OVERLAY_COLOURS)], False, [self._pt(x, y, h_px) for x, y in pts], 2
                )
        cart = env._cart
        cfg = env.cart_config
        if env._last_scan is not None:
            ox, oy = env._lidar.mount(cart.x, cart.y, cart.heading)
            ang = env.sensor_config.beam_angles() + cart.heading
            for r, a in zip(env._last_scan, ang, strict=True):
                if r < env.sensor_config.max_range_m:
                    pg.draw.line(
                        surf,
                        COLOURS["lidar"],
                        self._pt(ox, oy, h_px),
                        self._pt(ox + r * math.cos(a), oy + r * math.sin(a), h_px),
                        1,
                    )
        for a in env._actors:
            if a.kind == "person":
                pg.draw.circle(
                    surf, COLOURS["person"], self._pt(a.x, a.y, h_px), max(2, int(a.spec.radius_m * self.scale))
                )
            else:
                s = a.spec
                self._poly(
                    surf,
                    COLOURS["agv"],
                    rect_corners(a.x, a.y, a.heading, s.length_m / 2, s.length_m / 2, s.width_m / 2),
                    h_px,
                )
        corners = rect_corners(
            cart.x, cart.y, cart.heading, cfg.rear_overhang_m, cfg.front_from_rear_axle_m, cfg.width_m / 2
        )
        self._poly(surf, COLOURS["cart"], corners, h_px)
        front = 0.5 * (corners[1] + corners[2])
        pg.draw.line(surf, (0, 0, 0), self._pt(cart.x, cart.y, h_px), self._pt(*front, h_px), 2)
        if self.mode == "human":
            if self.window is None:
                self.window = pg.display.set_mode((w_px, h_px))
                self.clock = pg.time.Clock()
            self.window.blit(surf, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(np.array(pg.surfarray.pixels3d(surf)), (1, 0, 2)).copy()

    def close(self) -> None:
        if self.window is not None:
            self.pg.display.quit()
            self.window = None


#: matplotlib colours of the layout's parts (the top-down figures and the contact sheet)
PLOT_COLOURS = {"bed": "#4c9141", "pillar": "#555555", "clutter": "#a06e3c", "wall": "#282828", "depot": "#c8c8f0"}


def plot_layout(ax, layout, places: bool = False, title: str | None = None) -> None:
    """Draw any layout (beds along x or y, partition walls, clutter, the depot) on a matplotlib axis;
    with ``places`` also its named headland stretches and aisle mouths."""
    xs, ys = zip(*layout.depot.corners(), strict=True)
    ax.fill(xs, ys, color=PLOT_COLOURS["depot"], zorder=1)
    for kind, b in layout.obstacles():
        xs, ys = zip(*b.corners(), strict=True)
        ax.fill(xs, ys, color=PLOT_COLOURS[kind], zorder=2)
    ax.plot([0, layout.hall_length_m, layout.hall_length_m, 0, 0], [0, 0, layout.hall_width_m, layout.hall_width_m, 0],
            color=PLOT_COLOURS["wall"], lw=1.5, zorder=3)
    if places:
        for p in layout.places:
            px, py = zip(*p.points, strict=True)
            if p.kind == "stretch":
                ax.plot(px, py, color="#3c5ac8", lw=1.0, ls="--", zorder=4)
            elif p.name.endswith(".entry"):
                ax.plot(px, py, ">", color="#3c5ac8", ms=2.5, zorder=4)
            elif p.kind == "dead_end":
                ax.plot(px, py, "x", color="#c83232", ms=3, zorder=4)
    ax.set_xlim(-0.3, layout.hall_length_m + 0.3)
    ax.set_ylim(-0.3, layout.hall_width_m + 0.3)
    ax.set_aspect("equal")
    if title:
        ax.set_title(title, fontsize=7)
