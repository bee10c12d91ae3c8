"""Speed limit (Table 3, Eq. 14): the 2.0 m / 1.2 m / 1.0 m figures in constructed situations.

A point-mass cart runs at 10 Hz along a straight path with the limit applied: each cycle its speed
moves toward the limit, by at most ``a dt`` up and the limit's deceleration times ``dt`` down.
"""

import math

import numpy as np
import pytest

from planners.speed import (
    SpeedConfig,
    SpeedLimiter,
    SpeedReason,
    braking_speed,
    longitudinal_gaps,
)
from planners.types import CartState, Path, PerceivedObject, VehicleGeometry

GEO = VehicleGeometry()
FRONT = GEO.front_from_rear_axle_m
CRUISE = 4.0 / 3.6
CAUTIOUS = 2.0 / 3.6
DT = 0.1


def straight(x0, length=10.0, y=0.0):
    s = np.linspace(0.0, length, 101)
    return Path(x0 + s, np.full_like(s, y), np.zeros_like(s), np.zeros_like(s), s)


def person(x, y=0.0, vx=0.0, vy=0.0):
    return PerceivedObject(x_m=x, y_m=y, vx_mps=vx, vy_mps=vy, length_m=0.6, width_m=0.6, radius_m=0.3)


def true_gap(cart_x, obj):
    """Free space from the front bumper to the person's nearest point (straight, centred)."""
    return obj.x_m - 0.3 - (cart_x + FRONT)


def simulate(objects_at, t_end, v0=CRUISE, limiter=None):
    """Run the point-mass cart; ``objects_at(t)`` gives the perceived objects at time t."""
    limiter = limiter or SpeedLimiter()
    x, v, t = 0.0, v0, 0.0
    rec = []
    while t < t_end - 1e-9:
        objs = objects_at(t)
        lim = limiter.limit(CartState(x, 0.0, 0.0, v), straight(x), objs)
        v_new = float(np.clip(lim.limit_mps, v - lim.decel_mps2 * DT, v + GEO.max_accel_mps2 * DT))
        rec.append({"t": t, "x": x, "v": v, "v_new": v_new, "limit": lim, "objs": objs})
        x += 0.5 * (v + v_new) * DT
        v = max(v_new, 0.0)
        t += DT
    return rec


def test_standing_object_slows_from_2m_and_stops_with_1_2m():
    obj = person(FRONT + 3.1 + 0.3)  # a longitudinal gap of 3.1 m at t = 0
    rec = simulate(lambda t: [obj], 8.0)
    onset = next(r for r in rec if r["v_new"] < r["v"] - 1e-9)
    assert true_gap(onset["x"], obj) == pytest.approx(2.0, abs=0.2)
    assert rec[-1]["v"] == 0.0
    final_gap = true_gap(rec[-1]["x"], obj)
    assert 1.2 <= final_gap <= 1.6
    assert min(true_gap(r["x"], obj) for r in rec) >= 1.2
    assert all(r["limit"].reason is not SpeedReason.EMERGENCY for r in rec)
    assert rec[-1]["limit"].reason is SpeedReason.STOP
    # the limit reports the gap it used
    assert rec[-1]["limit"].gap_m == pytest.approx(final_gap, abs=0.02)


def test_resumes_cruise_when_the_way_clears():
    obj = person(FRONT + 3.1 + 0.3)
    rec = simulate(lambda t: [obj] if t < 6.0 else [], 10.0)
    stopped = [r for r in rec if 5.0 <= r["t"] < 6.0]
    assert all(r["v"] == 0.0 for r in stopped)
    assert rec[-1]["v"] == pytest.approx(CRUISE, abs=1e-9)
    assert rec[-1]["limit"].reason is SpeedReason.CRUISE


@pytest.mark.parametrize("leader_speed", [0.6, 0.4])
def test_leader_is_followed_at_1m_or_more(leader_speed):
    x0 = FRONT + 3.0 + 0.3

    def objs(t):
        return [person(x0 + leader_speed * t, vx=leader_speed)]

    rec = simulate(objs, 60.0)
    gaps = np.array([true_gap(r["x"], r["objs"][0]) for r in rec])
    assert gaps.min() >= 1.0
    late = gaps[len(gaps) // 2:]
    assert late.max() < 3.0  # it keeps up: following, not falling behind
    assert any(r["limit"].reason is SpeedReason.FOLLOW for r in rec)
    mean_v = np.mean([r["v"] for r in rec[len(rec) // 2:]])
    assert mean_v == pytest.approx(leader_speed, abs=0.05)


def test_leader_that_stops_dead_leaves_1_2m():
    x0 = FRONT + 3.0 + 0.3

    def objs(t):
        tt = min(t, 8.0)
        moving = t < 8.0
        return [person(x0 + 0.5 * tt, vx=0.5 if moving else 0.0)]

    rec = simulate(objs, 20.0)
    gaps = np.array([true_gap(r["x"], r["objs"][0]) for r in rec])
    assert rec[-1]["v"] == 0.0
    assert gaps.min() >= 1.2


def test_oncoming_person_cart_is_stopped_before_the_gap_falls_below_1_2m():
    x0 = FRONT + 8.0 + 0.3

    def objs(t):
        return [person(x0 - 1.0 * t, vx=-1.0)]

    rec = simulate(objs, 6.0)
    gaps = np.array([true_gap(r["x"], r["objs"][0]) for r in rec])
    first_below = int(np.argmax(gaps < 1.2))
    assert gaps[first_below] < 1.2  # the person does come that close (the cart cannot prevent it)
    assert rec[first_below]["v"] == 0.0
    onset = next(r for r in rec if r["v_new"] < r["v"] - 1e-9)
    assert true_gap(onset["x"], onset["objs"][0]) >= 2.0  # braking begins earlier for a closing object


def test_corridor_gap_geometry():
    path = straight(0.0)
    cfg = SpeedConfig()
    half = GEO.half_width_m + cfg.corridor_margin_m
    objs = [
        person(5.0),  # on the path
        person(4.0, y=half + 0.1),  # its edge reaches into the corridor
        person(3.0, y=half + 0.5),  # beside the corridor, standing
        person(6.0, y=-(half + 1.0), vy=1.0),  # crossing: enters the corridor within 1 s
        person(2.0, y=2.0, vx=1.0),  # walking parallel outside the corridor
        person(-1.0, vx=-0.5),  # behind the cart
    ]
    g = longitudinal_gaps(path, objs, GEO, cfg)
    assert g.gap_m[0] == pytest.approx(5.0 - 0.3 - FRONT, abs=1e-6)
    assert g.entry_time_s[0] == 0.0
    assert g.gap_m[1] == pytest.approx(4.0 - math.sqrt(0.3**2 - 0.1**2) - FRONT, abs=1e-6)
    assert math.isinf(g.gap_m[2])
    assert 0.0 < g.entry_time_s[3] <= 1.0
    assert g.gap_m[3] == pytest.approx(6.0 - FRONT - 0.3, abs=0.31)
    assert math.isinf(g.gap_m[4]) and math.isinf(g.gap_m[5])
    assert g.nearest == 3 or g.nearest == 1
    # a crossing person who has crossed no longer counts
    gone = longitudinal_gaps(path, [person(6.0, y=half + 0.5, vy=1.0)], GEO, cfg)
    assert math.isinf(gone.gap_m[0])


def test_braking_speed_formula():
    assert braking_speed(0.5, 0.0, 1.0, 0.0) == pytest.approx(1.0)
    assert braking_speed(-0.1, 0.0, 1.0, 0.0) == 0.0
    # with reaction time and a closing object the stop condition holds with equality
    d, c, b, tr = 2.0, 1.0, 1.0, 0.1
    v = float(braking_speed(d, c, b, tr))
    assert v * tr + v * v / (2 * b) + c * (tr + v / b) == pytest.approx(d)
    # an object moving away gets no credit
    assert braking_speed(d, -1.0, b, tr) == pytest.approx(braking_speed(d, 0.0, b, tr))


def test_task_caps_turning_avoiding_and_emergency():
    lim = SpeedLimiter()
    st = CartState(0.0, 0.0, 0.0, CRUISE)
    s = np.linspace(0, 6, 61)
    arc = Path(2.0 * np.sin(s / 2.0), 2.0 * (1 - np.cos(s / 2.0)), s / 2.0, np.full_like(s, 0.5), s)
    r = lim.limit(st, arc, [])
    assert r.reason is SpeedReason.TURNING and r.limit_mps == pytest.approx(CAUTIOUS)
    r = lim.limit(st, straight(0.0), [], lateral_offset_m=0.5)
    assert r.reason is SpeedReason.AVOIDING and r.limit_mps == pytest.approx(CAUTIOUS)
    assert r.decel_mps2 == GEO.service_brake_mps2
    r = lim.limit(st, straight(0.0), [])
    assert r.reason is SpeedReason.CRUISE and r.limit_mps == pytest.approx(CRUISE)
    # every candidate collides and contact is near: emergency stop
    r = lim.limit(st, straight(0.0), [], contact_s_m=0.8, blocked=True)
    assert r.reason is SpeedReason.EMERGENCY and r.limit_mps == 0.0
    assert r.decel_mps2 == GEO.emergency_brake_mps2
    # ... and far: a service-brake stop before the contact
    r = lim.limit(CartState(0.0, 0.0, 0.0, 0.3), straight(0.0), [], contact_s_m=3.0, blocked=True)
    assert r.reason in (SpeedReason.BRAKE, SpeedReason.CRUISE) and r.limit_mps > 0
    assert "every candidate collides" in r.detail
    with pytest.raises(ValueError):
        lim.limit(CartState(0.0, 0.0, 0.0, float("nan")), straight(0.0), [])
    with pytest.raises(ValueError):
        SpeedConfig(cautious_speed_mps=2.0)


def test_compiled_corridor_test_equals_the_numpy_reference():
    """longitudinal_gaps (compiled) against longitudinal_gaps_reference (numpy) on a bent path with
    people and boxes standing, crossing, walking along and leaving, some beyond reach."""
    from planners.speed import longitudinal_gaps_reference

    t = np.linspace(0.0, 0.5 * np.pi, 60)
    path = Path.from_xy(np.r_[np.column_stack([np.linspace(0, 6, 61)[:-1], np.zeros(60)]),
                              np.column_stack([6 + 4 * np.sin(t), 4 - 4 * np.cos(t)])])
    rng = np.random.default_rng(11)
    finite = 0
    for _ in range(200):
        objs = []
        for _ in range(rng.integers(1, 5)):
            x, y = rng.uniform(-2, 12), rng.uniform(-3, 7)
            vx, vy = rng.uniform(-1.2, 1.2, 2) * (rng.random() < 0.7)
            if rng.random() < 0.5:
                objs.append(PerceivedObject(x_m=x, y_m=y, vx_mps=vx, vy_mps=vy, radius_m=0.3,
                                            length_m=0.6, width_m=0.6))
            else:
                objs.append(PerceivedObject(x_m=x, y_m=y, vx_mps=vx, vy_mps=vy, heading_rad=rng.uniform(-3, 3),
                                            length_m=rng.uniform(0.6, 1.8), width_m=rng.uniform(0.4, 0.9)))
        got, want = longitudinal_gaps(path, objs, GEO), longitudinal_gaps_reference(path, objs, GEO)
        for name in ("gap_m", "entry_time_s", "closing_speed_mps", "along_speed_mps"):
            np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=0, atol=1e-12, err_msg=name)
        finite += int(np.isfinite(got.gap_m).sum())
    assert finite > 50  # plenty of objects are in the corridor


def test_braking_speed_of_numbers_equals_the_array_form():
    """braking_speed's float path (math) against its array path, bit for bit, over distances
    behind and ahead, closing and receding objects and reaction times, zero included."""
    rng = np.random.default_rng(8)
    d = np.concatenate([rng.uniform(-2.0, 30.0, 3000), [0.0, 1e-9, -1e-9]])
    c = np.concatenate([rng.uniform(-2.0, 3.0, 3000), [0.0, 0.0, 0.0]])
    c[::7] = 0.0
    for b, tr in ((1.0, 0.0), (1.5, 0.3), (4.0, 0.25)):
        want = braking_speed(d, c, b, tr)
        got = np.array([braking_speed(float(di), float(ci), b, tr) for di, ci in zip(d, c, strict=True)])
        assert all(isinstance(braking_speed(float(di), 0.0, b, tr), float) for di in d[:5])
        np.testing.assert_array_equal(got, want)
        assert (got == 0).any() and (got > 1.0).any()


def test_object_circles_memo_and_linspace_equal_numpy():
    """object_circles answers the same objects again from its memo (read-only arrays), equal bit
    for bit to a fresh computation and to np.linspace's spacing of a box's circles."""
    from planners.speed import _linspace, _object_circles, object_circles

    rng = np.random.default_rng(5)
    for _ in range(300):
        a, b = rng.uniform(-5, 5, 2)
        n = int(rng.integers(2, 9))
        half = abs(a) * 10.0 ** rng.integers(-12, 2)
        for lo, hi in ((a, b), (-half, half), (a, a)):
            assert np.array_equal(np.array(_linspace(lo, hi, n)), np.linspace(lo, hi, n))
    objs = [PerceivedObject(x_m=1.0, y_m=2.0, radius_m=0.3),
            PerceivedObject(x_m=4.0, y_m=-1.0, vx_mps=0.5, heading_rad=0.7, length_m=1.7, width_m=0.5),
            PerceivedObject(x_m=0.0, y_m=0.0, heading_rad=-2.0, length_m=0.4, width_m=1.3)]
    first = object_circles(objs)
    again = object_circles(list(objs))  # a new list of the same objects: the memo's answer
    assert all(x is y for x, y in zip(first, again, strict=True))
    assert not first[0].flags.writeable
    fresh = _object_circles(objs)
    assert all(np.array_equal(x, y) and x.dtype == y.dtype and x.flags.c_contiguous
               for x, y in zip(first, fresh, strict=True))
    moved = [objs[0], PerceivedObject(x_m=4.5, y_m=-1.0, length_m=1.7, width_m=0.5)]
    other = object_circles(moved)
    assert other[0].shape == (1 + 5, 2) and np.array_equal(other[0], _object_circles(moved)[0])
    assert object_circles([])[0].shape == (0, 2)


def test_peak_curvature_within_equals_numpy():
    from planners.speed import _peak_curvature_within

    rng = np.random.default_rng(2)
    for _ in range(500):
        n = int(rng.integers(2, 40))
        s = np.sort(rng.uniform(0, 5, n))
        s[0] = 0.0
        k = rng.normal(0, 0.3, n)
        lim = float(rng.uniform(0, 5))
        assert _peak_curvature_within(s, k, lim) == float(np.max(np.abs(k[s <= lim])))
    with pytest.raises(ValueError):
        _peak_curvature_within(np.array([1.0, 2.0]), np.array([0.1, 0.2]), 0.5)
