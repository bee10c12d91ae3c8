"""Each scenario's situation really happens, for every seed: a blind cart (cruise, no reaction)
runs into the conflict, and a crude careful driver shows the scenario can be passed.

Numbers from the env's own safety figures over 20 seeds per scenario.
"""

import math

import numpy as np
import pytest
import shapely

import scenarios
from tests.scenarios.drivers import drive

SEEDS = range(20)
CRUISE = 4.0 / 3.6


def _first(rec, pred):
    return next((r for r in rec if pred(r)), None)


def _last_in_path(rec, key):
    return max(r["time_s"] for r in rec if math.isfinite(r[key]))


def _blind_and_careful(name, near_miss_m=None):
    """Blind and careful records over 20 seeds, with the checks every obstacle scenario shares:
    the blind cart hits the actor (or, with ``near_miss_m``, passes closer than that) and fails
    the criteria, for every seed; the careful driver passes them for every seed."""
    env = scenarios.make_env(name)
    blind, careful = [], []
    for seed in SEEDS:
        rec = drive(env, "blind", seed=seed)
        hit = _first(rec, lambda r: r["contact"])
        if near_miss_m is None or hit is not None:
            assert hit is not None, f"{name} seed {seed}: a blind cart at cruise speed never touches the actor"
            assert hit["contact"]["kind"] in ("person", "agv")
        else:
            gap = min(min(r["gap_person_m"], r["gap_agv_m"]) for r in rec)
            assert gap < near_miss_m, f"{name} seed {seed}: a blind cart passes the actor at {gap:.2f} m"
        assert not scenarios.judge(name, rec).passed
        blind.append(rec)
        rec = drive(env, "careful", seed=seed)
        v = scenarios.judge(name, rec)
        assert v.passed, f"{name} seed {seed}: {v.reasons}"
        careful.append(rec)
    return blind, careful


def test_lateral_crossing_conflict_for_every_seed():
    # with the paper's timing (crossed by 2.8 s) a blind cart reaches the crossing line just as
    # the person leaves it: a hit for some seeds, a near miss (< 0.5 m, SPEC.md) for the others
    blind, careful = _blind_and_careful("lateral-crossing", near_miss_m=0.5)
    for rec in blind:
        # the person walks off from standing, so the gap is first reported once they are predicted
        # to reach the corridor within 3 s; it reaches the 2 m threshold at about T = 1 s
        g0 = _first(rec, lambda r: math.isfinite(r["long_gap_person_m"]))["long_gap_person_m"]
        assert 2.0 < g0 <= 3.4
        t2 = _first(rec, lambda r: r["long_gap_person_m"] <= 2.0)["time_s"]
        assert 0.7 <= t2 <= 1.3
    for rec in careful:
        assert 2.5 <= _last_in_path(rec, "long_gap_person_m") <= 3.1  # crossed by about 2.8 s


def test_forward_braking_conflict_for_every_seed():
    blind, careful = _blind_and_careful("forward-braking")
    for rec in blind:
        assert 1.4 <= _first(rec, lambda r: r["long_gap_m"] <= 2.0)["time_s"] <= 2.6  # T = 2 s
    for rec in careful:
        assert min(r["speed_mps"] for r in rec) <= 0.05  # it had to stop: no room to pass in the aisle


def test_codirectional_conflict_for_every_seed():
    blind, careful = _blind_and_careful("codirectional")
    for rec in blind:
        assert _first(rec, lambda r: math.isfinite(r["long_gap_person_m"]))["time_s"] <= 1.3  # enters at T = 1 s
        assert _first(rec, lambda r: r["long_gap_person_m"] < 1.0) is not None
    for rec in careful:
        assert max(r["speed_mps"] for r in rec[150:]) >= 0.9 * CRUISE  # it sped away: back to cruise


def test_oncoming_conflict_for_every_seed():
    blind, careful = _blind_and_careful("oncoming")
    env = scenarios.make_env("oncoming")
    for seed in SEEDS:
        rec = drive(env, "hold", seed=seed)
        assert rec[0]["long_gap_m"] < 4.0  # in the path at t = 0
        assert min(r["long_gap_m"] for r in rec) < 2.0  # comes within 2 m of a cart holding still
        assert not any(r["contact"] for r in rec)  # and turns out of the path before it reaches it
    for rec in careful:
        assert _first(rec, lambda r: r["speed_mps"] <= 0.05)["time_s"] <= 2.5  # stopped by about T = 2 s


def test_operator_following_conflict_for_every_seed():
    blind, careful = _blind_and_careful("operator-following")
    for rec in blind:
        assert _first(rec, lambda r: r["long_gap_person_m"] < 1.0)["time_s"] < 4.2  # before the step-out
    for rec in careful:
        assert _first(rec, lambda r: r["long_gap_person_m"] <= 2.0)["time_s"] <= 1.5  # slow down by ~1 s
        assert 4.4 <= _last_in_path(rec, "long_gap_person_m") <= 6.2  # steps out at 4.2 .. 4.8 s


def test_leader_agv_conflict_for_every_seed():
    blind, careful = _blind_and_careful("leader-agv")
    for rec in blind:
        assert _first(rec, lambda r: r["long_gap_agv_m"] < 1.0)["time_s"] < 9.0
    for rec in careful:
        speeds = np.array([r["speed_mps"] for r in rec])
        assert speeds.min() <= 0.05  # stopped behind the stopped leader
        assert speeds[-50:].max() >= 0.8  # and moved on behind it


# ---------------------------------------------------------------------- route and coverage
def test_route_clutter_blocks_the_straight_way_and_the_route_is_driven():
    sc = scenarios.load("route")
    straight = shapely.LineString([(2.2, 1.0), (2.2, 11.2), (27.5, 11.2)]).buffer(0.425)
    assert any(b.polygon().intersects(straight) for b in sc.layout.clutter)
    env = scenarios.make_env("route")
    for seed in SEEDS:
        rec = drive(env, "blind", seed=seed)
        assert rec[-1]["is_success"] and not any(r["contact"] for r in rec), f"seed {seed}"
        # it passes the clutter closely: the detour matters
        assert min(r["gap_static_m"] for r in rec) < 0.6


def test_coverage_route_is_drivable_at_the_turning_radius():
    sc = scenarios.load("coverage")
    k = np.abs(sc.route.curvature_per_m)
    assert k.max() <= 1.0 / 1.13
    env = scenarios.make_env("coverage")
    for seed in SEEDS:  # every start the ranges allow is a valid one
        env.reset(seed=seed)


@pytest.mark.parametrize("seed", [0, 7])
def test_coverage_drives_every_aisle(seed):
    env = scenarios.make_env("coverage")
    rec = drive(env, "blind", seed=seed)
    v = scenarios.judge("coverage", rec, env.unwrapped.episode)
    assert v.passed, v.reasons
    assert len([k for k in v.figures if k.startswith("aisle")]) == 6


@pytest.mark.slow
def test_coverage_drives_every_aisle_for_20_seeds():
    env = scenarios.make_env("coverage")
    for seed in SEEDS:
        rec = drive(env, "blind", seed=seed)
        v = scenarios.judge("coverage", rec, env.unwrapped.episode)
        assert v.passed, (seed, v.reasons)
