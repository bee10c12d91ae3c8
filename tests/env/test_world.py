"""The simulated world: the cart's kinematics, contacts, lidar, gaps, actors, layouts."""

import math

import gymnasium as gym
import numpy as np
import pymunk
import pytest
import shapely

import greenspray_env  # noqa: F401
from greenspray_env import ActorEvent, ActorSpec, Box, CartConfig, GreenhouseEnv, LayoutError, build_layout
from greenspray_env.actors import Actor
from greenspray_env.cart import Cart, action_to_controls, controls_to_action
from greenspray_env.env import EpisodeSpec
from greenspray_env.geometry import rect_corners
from greenspray_env.route import route_from
from greenspray_env.world import World


def drive(cart_cfg, v0, accel, steer, seconds, dt=0.02):
    lay = build_layout(n_beds=1, bed_length_m=4.0, headland_width_m=20.0, aisle_width_m=20.0)
    cart = Cart(cart_cfg, 10.0, 5.0, 0.0, speed=v0)
    cart.steer = steer
    world = World(lay, cart, [])
    pts = []
    for _ in range(int(round(seconds / dt))):
        world.step(accel, steer, dt)
        pts.append((cart.x, cart.y))
    return np.array(pts), cart


def test_turning_radius_matches_config_within_2_percent():
    cfg = CartConfig()
    pts, _ = drive(cfg, 1.0, 0.0, cfg.max_steer_rad, seconds=7.0)
    # fit a circle (algebraic least squares)
    A = np.column_stack([2 * pts[:, 0], 2 * pts[:, 1], np.ones(len(pts))])
    b = (pts**2).sum(axis=1)
    cx, cy, c = np.linalg.lstsq(A, b, rcond=None)[0]
    radius = math.sqrt(c + cx * cx + cy * cy)
    assert radius == pytest.approx(cfg.min_turn_radius_m, rel=0.02)
    # and the circle closes on itself instead of spiralling
    spread = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy)
    assert spread.max() - spread.min() < 1e-6


@pytest.mark.parametrize("brake", ["service", "emergency"])
def test_stopping_distance_matches_config_within_2_percent(brake):
    cfg = CartConfig()
    a = cfg.service_brake_mps2 if brake == "service" else cfg.emergency_brake_mps2
    v0 = 4.0 / 3.6
    pts, cart = drive(cfg, v0, -a, 0.0, seconds=3.0)
    assert cart.speed == 0.0
    assert pts[-1, 0] - 10.0 == pytest.approx(v0 * v0 / (2 * a), rel=0.02)


def test_acceleration_and_steering_rate_limits():
    cfg = CartConfig()
    _, cart = drive(cfg, 0.0, 10.0, 0.0, seconds=1.0)
    assert cart.speed == pytest.approx(cfg.max_accel_mps2 * 1.0)
    lay = build_layout(n_beds=1, bed_length_m=4.0, headland_width_m=20.0, aisle_width_m=20.0)
    cart = Cart(cfg, 10.0, 5.0, 0.0, speed=0.5)
    world = World(lay, cart, [])
    world.step(0.0, cfg.max_steer_rad, 0.1)
    assert cart.steer == pytest.approx(cfg.max_steer_rate_radps * 0.1)


def test_action_mapping_round_trips():
    cfg = CartConfig()
    for ua, us in [(1.0, -1.0), (-1.0, 0.5), (0.3, 0.0), (-0.4, -0.2)]:
        a, d = action_to_controls(ua, us, cfg)
        assert controls_to_action(a, d, cfg) == pytest.approx((ua, us))
    assert action_to_controls(-0.4, 0.0, cfg)[0] == pytest.approx(-cfg.service_brake_mps2)


def _footprint(info, cfg):
    c = info["cart"]
    return shapely.Polygon(
        rect_corners(
            c["x_m"], c["y_m"], c["heading_rad"], cfg.rear_overhang_m, cfg.front_from_rear_axle_m, cfg.width_m / 2
        )
    )


def test_driving_into_a_bed_terminates_at_the_step_it_happens():
    env = GreenhouseEnv(route=[(8.0, 0.8), (20.0, 0.8)], start_jitter=(0, 0, 0))
    _, info = env.reset(seed=0)
    beds = shapely.unary_union(env.layout.obstacle_polygons())
    cfg = env.cart_config
    for step in range(200):
        was_clear = not _footprint(info, cfg).intersects(beds)
        _, reward, term, trunc, info = env.step(np.array([0.6, 0.6], dtype=np.float32))
        hit = _footprint(info, cfg).intersects(beds)
        if term:
            assert info["contact"]["kind"] == "bed" and was_clear and hit
            assert info["reward_terms"]["contact"] < 0 and info["cost"] == 1.0
            assert info["safety"]["gap_crops_m"] == 0.0
            break
        assert not hit, f"footprint overlaps a bed at step {step} but the episode goes on"
    else:
        pytest.fail("the cart never hit the bed")


def test_contact_at_top_speed_is_not_missed():
    """No tunnelling: full speed head-on into a pillar, and into a standing person."""
    lay = build_layout()
    pillar = next(p for p in lay.pillars if p.name == "pillar_e1")
    # an episode source: a task given to the constructor may not route the cart into a pillar
    into = EpisodeSpec(lay, route_from([(pillar.x_m - 2.5, pillar.y_m), (pillar.x_m + 0.3, pillar.y_m)], 0.0),
                       (pillar.x_m - 2.5, pillar.y_m, 0.0))
    env = GreenhouseEnv(episodes=lambda rng, seed=None: into, cart={"max_speed_mps": 2.0})
    env.reset(seed=0)
    env._cart.speed = 2.0
    for _ in range(40):
        *_, term, _, info = env.step(np.array([1.0, 0.0]))
        if term:
            break
    assert info["contact"] == {"kind": "pillar", "name": "pillar_e1", "time_s": pytest.approx(info["time_s"])}
    person = ActorSpec("person", ((14.0, 0.8),), 0.0, name="bob")
    env = GreenhouseEnv(route=[(6.0, 0.8), (20.0, 0.8)], actors=[person], start_jitter=(0, 0, 0))
    env.reset(seed=0)
    env._cart.speed = 1.5
    for _ in range(100):
        *_, term, _, info = env.step(np.array([1.0, 0.0]))
        if term:
            break
    assert info["contact"]["kind"] == "person" and info["contact"]["name"] == "bob"
    # the front bumper is where the person's disc starts (within one substep of travel)
    assert info["cart"]["x_m"] + 0.995 == pytest.approx(14.0 - 0.3, abs=0.04)


def test_substep_that_could_tunnel_is_refused():
    with pytest.raises(ValueError, match="physics substep"):
        GreenhouseEnv(cart={"max_speed_mps": 10.0})


def test_lidar_agrees_with_pymunk_ray_queries():
    actors = [ActorSpec("person", ((6.0, 0.9),), 0.0), ActorSpec("agv", ((2.0, 5.0), (2.0, 9.0)), 0.0)]
    env = GreenhouseEnv(actors=actors, start_jitter=(0, 0, 0))
    env.reset(seed=0)
    cart = env._cart
    ranges = env._lidar.scan(cart.x, cart.y, cart.heading, env.world.actor_table)
    ox, oy = env._lidar.mount(cart.x, cart.y, cart.heading)
    r = env.sensor_config.max_range_m
    filt = pymunk.ShapeFilter(mask=pymunk.ShapeFilter.ALL_MASKS() ^ 0b1)
    for ang, got in zip(env.sensor_config.beam_angles() + cart.heading, ranges, strict=True):
        end = (ox + r * math.cos(ang), oy + r * math.sin(ang))
        hit = env.world.space.segment_query_first((ox, oy), end, 0.0, filt)
        want = r if hit is None else hit.alpha * r
        assert got == pytest.approx(want, abs=1e-6)
    assert ranges.min() < r  # something was seen


def test_lidar_beam_count_and_range_configurable():
    env = gym.make("GreenSpray/Greenhouse-v0", sensors={"n_beams": 8, "max_range_m": 3.0})
    obs, _ = env.reset(seed=0)
    assert obs.shape == (18,) and np.all(obs[:8] <= 1.0)


def test_footprint_gap_to_a_person_is_free_space_distance():
    person = ActorSpec("person", ((9.0, 0.8),), 0.0)
    env = GreenhouseEnv(route=[(6.0, 0.8), (20.0, 0.8)], actors=[person], start_jitter=(0, 0, 0))
    _, info = env.reset(seed=0)
    front = 6.0 + 0.995
    assert info["safety"]["gap_person_m"] == pytest.approx(9.0 - 0.3 - front)
    assert info["safety"]["long_gap_person_m"] == pytest.approx(9.0 - 0.3 - front)
    assert info["safety"]["gap_crops_m"] == pytest.approx(1.6 - 0.8 - 0.425)


def test_crossing_person_counts_once_predicted_to_enter_the_corridor():
    # walks toward the corridor from the side at 1 m/s, 1.5 m out: enters in ~0.8 s
    person = ActorSpec("person", ((12.0, 2.3 + 0.8), (12.0, 0.35)), 1.0)
    lay = build_layout(n_beds=1, aisle_width_m=6.0, bed_length_m=4.0, headland_width_m=10.0)
    env = GreenhouseEnv(layout=lay, route=[(6.0, 3.0), (20.0, 3.0)], actors=[person], start_jitter=(0, 0, 0))
    env.reset(seed=0)
    *_, info = env.step(np.zeros(2))
    lg = info["safety"]["long_gap_person_m"]
    assert lg == pytest.approx(12.0 - 0.3 - (6.0 + 0.995), abs=0.05)


def test_compiled_actor_gaps_agree_with_the_readable_reference():
    """geometry.actor_gaps (one compiled pass over the actor table) against safety.longitudinal_gap
    and shapely's polygon distance, for random people and AGVs around a route with a bend."""
    from greenspray_env.actors import actor_table
    from greenspray_env.geometry import actor_gaps
    from greenspray_env.route import route_from
    from greenspray_env.safety import LONG_GAP_WINDOW, longitudinal_gap

    route = route_from([(2.0, 0.8), (14.0, 0.8), (14.0, 9.0)], corner_radius_m=1.3)
    rng = np.random.default_rng(7)
    cfg = CartConfig()
    front, half_w = cfg.front_from_rear_axle_m, 0.5 * cfg.width_m
    checked = 0
    for _ in range(60):
        s_cart = rng.uniform(0.0, 10.0)
        hint, _, _ = route.project(*route.sample(s_cart)[:2])
        x, y, h, _ = route.sample(s_cart)
        corners = rect_corners(float(x), float(y), float(h), cfg.rear_overhang_m, front, half_w)
        specs = []
        for _ in range(4):
            kind = "person" if rng.random() < 0.5 else "agv"
            px, py = rng.uniform(4.0, 17.0), rng.uniform(-1.0, 7.0)
            ang = rng.uniform(-math.pi, math.pi)
            specs.append(ActorSpec(kind, ((px, py), (px + math.cos(ang), py + math.sin(ang))), 1.0,
                                   length_m=rng.uniform(0.8, 1.6), width_m=rng.uniform(0.5, 1.0)))
        actors = [Actor(sp, track_id=k) for k, sp in enumerate(specs)]
        for a in actors:
            a.advance(0.0, 0.5)  # moving: velocities set
        tab = actor_table(actors)
        got = actor_gaps(corners, tab, route.xy, route.heading_rad, route.s_m, hint, LONG_GAP_WINDOW,
                         s_cart + front, half_w, 3.0)
        cart_poly = shapely.Polygon(corners)
        for k, a in enumerate(actors):
            sp = a.spec
            if a.kind == "person":
                foot = shapely.Point(a.x, a.y).buffer(sp.radius_m, quad_segs=64)
                h_along = h_across = sp.radius_m
            else:
                half_l = sp.length_m / 2
                foot = shapely.Polygon(rect_corners(a.x, a.y, a.heading, half_l, half_l, sp.width_m / 2))
                rel = a.heading - route.heading_rad[hint]
                cr, sr = abs(math.cos(rel)), abs(math.sin(rel))
                h_along = 0.5 * (sp.length_m * cr + sp.width_m * sr)
                h_across = 0.5 * (sp.length_m * sr + sp.width_m * cr)
            assert got[k, 0] == pytest.approx(cart_poly.distance(foot), abs=2e-3)
            want = longitudinal_gap(route, s_cart + front, a.x, a.y, a.vx, a.vy, h_along, h_across, half_w, 3.0, hint)
            assert got[k, 1] == pytest.approx(want, abs=1e-9) or (math.isinf(want) and math.isinf(got[k, 1]))
            checked += math.isfinite(want)
    assert checked > 20  # the sample puts plenty of actors in the cart's path


def test_actor_script_events():
    spec = ActorSpec(
        "person",
        ((0.0, 0.0), (100.0, 0.0)),
        1.0,
        start_time_s=1.0,
        events=(ActorEvent(3.0, "stop"), ActorEvent(5.0, "go"), ActorEvent(7.0, "step_out", 1.5)),
        accel_mps2=100.0,
    )
    a = Actor(spec, 0)
    space = pymunk.Space()
    a.add_to(space)
    xs = []
    dt = 0.02
    for k in range(600):
        a.advance(k * dt, dt)
        xs.append((a.x, a.y, a.speed))
    xs = np.array(xs)
    at = lambda s: xs[int(round(s / dt)) - 1]  # noqa: E731
    assert at(1.0)[0] == 0.0  # waits for its start time
    assert at(3.0)[0] == pytest.approx(2.0, abs=0.05)
    assert at(5.0)[0] == pytest.approx(at(3.0)[0], abs=0.05)  # stopped
    assert at(7.0)[0] == pytest.approx(4.0, abs=0.1)
    assert at(12.0)[1] == pytest.approx(1.5) and at(12.0)[2] == 0.0  # stepped out to the left, stands


def test_bad_layouts_are_refused_with_every_reason():
    with pytest.raises(LayoutError) as e:
        build_layout(aisle_width_m=0.9, clutter=[Box(10.0, 1.5, 1.0, 1.0, name="tray")])
    msg = str(e.value)
    assert "narrower than" in msg and "overlaps" in msg and "tray" in msg
    with pytest.raises(LayoutError, match="depot .* inside bed"):
        build_layout(depot=Box(10.0, 2.1, 1.0, 0.5, name="depot"))
    with pytest.raises(LayoutError, match="n_beds"):
        build_layout(n_beds=0)


def test_start_inside_a_bed_is_refused():
    with pytest.raises(LayoutError, match="inside bed 'bed0'"):
        GreenhouseEnv(route=[(10.0, 2.0), (20.0, 2.0)])


def test_actor_can_start_already_moving():
    walking = Actor(ActorSpec("person", ((0.0, 0.0), (10.0, 0.0)), 1.2, initial_speed_mps=1.2), 0)
    standing = Actor(ActorSpec("person", ((0.0, 0.0), (10.0, 0.0)), 1.2), 1)
    walking.advance(0.0, 0.1)
    standing.advance(0.0, 0.1)
    assert walking.x == pytest.approx(0.12) and walking.vx == pytest.approx(1.2)
    assert standing.x < walking.x
    with pytest.raises(ValueError, match="initial_speed_mps"):
        ActorSpec("person", ((0.0, 0.0),), 1.0, initial_speed_mps=-1.0)


def test_route_keeps_its_waypoints_as_given_and_rounds_only_the_samples():
    from greenspray_env.route import Route

    wp = np.array([[2.0, 1.0], [2.0, 8.0], [20.0, 8.0]])
    r = Route(wp, corner_radius_m=1.3)
    np.testing.assert_array_equal(r.waypoints, wp)  # the corners a planner plans through
    assert np.abs(r.curvature_per_m).max() == pytest.approx(1 / 1.3, rel=0.05)  # the samples are filleted
    assert np.hypot(*(r.xy - wp[1]).T).min() > 0.3  # and cut the corner
