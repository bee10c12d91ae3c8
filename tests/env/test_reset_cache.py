"""What a reset reuses (static geometry per layout, the space of the last episode) changes nothing."""

import gymnasium as gym
import numpy as np

import greenspray_env  # noqa: F401
from greenspray_env import ActorEvent, ActorSpec, GreenhouseEnv, build_layout
from greenspray_env.layout import Box
from greenspray_env.world import static_geometry

ACTORS = (
    ActorSpec("person", ((12.0, 0.3), (12.0, 1.3), (12.5, 1.3), (12.5, 0.3)), 0.8, name="crosser"),
    ActorSpec("agv", ((27.0, 0.8), (5.0, 0.8)), 0.6, events=(ActorEvent(8.0, "stop"), ActorEvent(10.0, "go"))),
)


def episode(env, seed, n=250):
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs.tobytes()]
    for _ in range(n):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        a[0] = abs(a[0])
        obs, r, te, tr, info = env.step(a)
        out.append((obs.tobytes(), r, te, tr, repr(info["contact"]), repr(sorted(info["safety"].items()))))
        if te or tr:
            break
    return out


def test_a_reset_after_other_episodes_gives_the_fresh_env_episode():
    kw = {"actors": ACTORS, "sim": {"terminate_on_contact": False}}
    used = GreenhouseEnv(**kw)
    for s in (5, 6, 7):
        episode(used, s)  # episodes with contacts: the space keeps cached arbiters of the old carts
    space = used.world.space
    again = episode(used, 9)
    assert used.world.space is space  # the space and its static shapes were taken over
    assert again == episode(GreenhouseEnv(**kw), 9)


def test_scenario_episodes_are_the_same_after_reuse():
    a = gym.make("GreenSpray/Oncoming-v0")
    for s in (1, 2):
        episode(a, s, 100)
    assert episode(a, 3, 150) == episode(gym.make("GreenSpray/Oncoming-v0"), 3, 150)


def test_static_geometry_is_cached_per_layout_object_and_matches_the_layout():
    lay = build_layout(n_beds=2, clutter=(Box(2.0, 5.0, 0.5, 0.5, 0.3, name="crate"),))
    g = static_geometry(lay)
    assert static_geometry(lay) is g
    assert g.kinds.count("wall") == 4 and g.kinds.count("clutter") == 4
    assert len(g.segments) == 4 * len(lay.obstacles()) + 4
    for (kind, name, corners), (k2, b) in zip(g.obstacles, lay.obstacles(), strict=True):
        assert (kind, name) == (k2, b.name)
        assert np.allclose(corners, list(b.polygon().exterior.coords)[:4])
    other = build_layout(n_beds=3)
    assert static_geometry(other) is not g and len(static_geometry(other).boxes) == len(other.obstacles())


def test_the_bounding_box_test_never_skips_a_box_that_intersects():
    """``Box.may_touch`` (the reset's episode check and the layout's point and segment checks skip
    shapely where the bounding boxes are apart) is never False where shapely finds an intersection:
    rotated boxes against footprints, discs and segments near, touching and apart."""
    import shapely
    import shapely.affinity

    rng = np.random.default_rng(4)
    hits = 0
    for _ in range(3000):
        b = Box(*rng.uniform(0, 4, 2), *rng.uniform(0.05, 3, 2), heading_rad=float(rng.uniform(-4, 4)))
        kind = rng.integers(3)
        if kind == 0:
            g = Box(*rng.uniform(0, 4, 2), *rng.uniform(0.05, 3, 2), heading_rad=float(rng.uniform(-4, 4))).polygon()
        elif kind == 1:
            g = shapely.Point(*rng.uniform(-1, 5, 2)).buffer(float(rng.uniform(0, 1)))
        else:
            g = shapely.LineString(rng.uniform(-1, 5, (2, 2))).buffer(float(rng.uniform(0, 0.5)))
        if rng.random() < 0.2:  # touching: the geometry shifted onto a corner of the box
            cx, cy = b.corners()[int(rng.integers(4))]
            gx, gy = g.exterior.coords[0]
            g = shapely.affinity.translate(g, cx - gx, cy - gy)
        inter = b.polygon().intersects(g)
        hits += inter
        assert b.may_touch(g.bounds) or not inter
    assert hits > 300  # the case that matters was tried


def test_in_hall_from_bounds_agrees_with_shapely():
    """``Layout.in_hall`` decides from a geometry's bounds where they settle it and asks shapely
    otherwise: the answer is shapely's ``contains`` of the tolerant hall box for points, footprints,
    discs and lines inside, outside, across the wall and lying on it (exactly at the tolerance)."""
    import shapely
    from shapely.geometry import box

    lay = build_layout(n_beds=3)
    L, W, e = lay.hall_length_m, lay.hall_width_m, 1e-6
    hall = box(-e, -e, L + e, W + e)
    rng = np.random.default_rng(11)
    edge_xs, edge_ys = (-e, 0.0, L, L + e), (-e, 0.0, W, W + e)
    seen = {True: 0, False: 0}
    for _ in range(3000):
        kind = int(rng.integers(5))
        x, y = rng.uniform(-1, L + 1), rng.uniform(-1, W + 1)
        if rng.random() < 0.4:  # on an edge of the tolerant box (or of the hall itself)
            if rng.random() < 0.5:
                x = float(rng.choice(edge_xs))
            else:
                y = float(rng.choice(edge_ys))
        if kind == 0:
            g = shapely.Point(x, y)
        elif kind == 1:
            g = Box(x, y, *rng.uniform(0.05, 2, 2), heading_rad=float(rng.choice([0.0, rng.uniform(-3, 3)]))).polygon()
        elif kind == 2:
            g = shapely.Point(x, y).buffer(float(rng.uniform(0.01, 1)))
        elif kind == 3:
            g = shapely.LineString([(x, y), (x + rng.uniform(-2, 2), y + rng.uniform(-2, 2))])
        else:
            g = shapely.LineString([(x, y), (x, y + 1.0)] if rng.random() < 0.5 else [(x, y), (x + 1.0, y)])
        want = hall.contains(g)
        assert lay.in_hall(g) == want, g.wkt
        seen[want] += 1
    assert lay.in_hall(shapely.Point()) == hall.contains(shapely.Point())  # empty geometry: shapely decides
    assert min(seen.values()) > 300
