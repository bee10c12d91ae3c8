"""The pass criteria give pass and fail, with reasons, on hand-made records."""

import math

import pytest

from scenarios import CRITERIA, judge

INF = math.inf
V = 4.0 / 3.6


def rec(rows, **const):
    """Steps from (time, speed, long gap) rows; the gap goes to every longitudinal gap key."""
    out = []
    for t, v, g in rows:
        step = {
            "time_s": t,
            "speed_mps": v,
            "long_gap_m": g,
            "long_gap_person_m": g,
            "long_gap_agv_m": g,
            "gap_person_m": INF,
            "gap_agv_m": INF,
            "gap_crops_m": 0.5,
            "gap_static_m": 0.5,
            "cost": 0.0,
            "contact": None,
            "is_success": False,
            "cross_track_m": 0.02,
        }
        step.update(const)
        out.append(step)
    return out


def crossing(onset_gap):
    """Cruise toward a crossing person, brake from ``onset_gap``, the person clears, cruise again."""
    rows, g, v, t = [], 3.1, V, 0.0
    braking = False
    while t < 6.0:
        t = round(t + 0.1, 1)
        braking = braking or g <= onset_gap
        v = max(0.3, v - 0.1) if braking and t < 2.8 else min(V, v + 0.05)
        g = g - v * 0.1 if t < 2.8 else INF
        rows.append((t, v, g))
    return rec(rows)


def test_lateral_crossing_pass_and_late_deceleration_fail():
    ok = judge("lateral-crossing", crossing(2.05))
    assert ok.passed, ok.reasons
    assert ok.figures["decel_onset_gap_m"] >= 1.8
    late = judge("lateral-crossing", crossing(1.4))
    assert not late.passed
    assert any(r.startswith("deceleration began at a gap of 1.3") and "after the 2.0 m threshold" in r
               for r in late.reasons), late.reasons


def test_lateral_crossing_without_deceleration_or_resume_fails():
    blind = rec([(0.1 * k, V, 3.1 - V * 0.1 * k) for k in range(1, 27)] + [(2.8, V, INF), (2.9, V, INF)])
    v = judge("lateral-crossing", blind)
    assert not v.passed and any(r.startswith("no deceleration before the gap") for r in v.reasons)
    stuck = crossing(2.05)
    for s in stuck:
        if s["time_s"] > 2.8:
            s["speed_mps"] = 0.2
    v = judge("lateral-crossing", stuck)
    assert not v.passed and any(r.startswith("cruise not resumed") for r in v.reasons)


def test_forward_braking_stop_margin():
    def stop_at(g_stop):
        approach = [(0.1 * k, V, 3.2 - 0.06 * k) for k in range(1, 20)]  # to 2.06 m at 1.9 s
        brake = [(2.0 + 0.1 * k, max(0.0, V - 0.12 * k), 2.0 - (2.0 - g_stop) * min(1.0, k / 9)) for k in range(1, 10)]
        hold = [(3.0 + 0.1 * k, 0.0, g_stop) for k in range(30)]
        go = [(6.0 + 0.1 * k, 0.3, g_stop + 0.05 * k) for k in range(1, 10)]
        return rec(approach + brake + hold + go)

    ok = judge("forward-braking", stop_at(1.3))
    assert ok.passed, ok.reasons
    v = judge("forward-braking", stop_at(0.9))
    assert not v.passed and any(r.startswith("stopped with a gap of 0.90 m < 1.2 m") for r in v.reasons), v.reasons
    never = rec([(0.1 * k, 0.5, 1.5) for k in range(1, 30)])
    v = judge("forward-braking", never)
    assert not v.passed and any(r.startswith("never came to a standstill") for r in v.reasons)


def test_forward_braking_creeping_while_blocked_fails():
    rows = [(0.1 * k, 0.0, 1.3) for k in range(1, 20)] + [(2.0, 0.04, 1.1), (2.1, 0.0, 1.1)]
    v = judge("forward-braking", rec(rows))
    assert not v.passed and any(r.startswith("crept to a gap of 1.10 m") for r in v.reasons)


def test_leader_kept_at_a_distance_by_standing_still_is_not_followed():
    still = rec([(0.1 * k, 0.0, 1.5) for k in range(1, 60)], gap_agv_m=1.5)
    v = judge("leader-agv", still)
    assert not v.passed and any(r.startswith("the leader was not followed") for r in v.reasons), v.reasons


def test_contact_fails_with_what_was_hit():
    r = crossing(2.05)
    r[20]["contact"] = {"kind": "person", "name": "worker", "time_s": 2.1}
    v = judge("lateral-crossing", r)
    assert not v.passed and v.reasons[0].startswith("contact with person 'worker' at t = 2.1 s, the cart moving")
    assert v.failure_types == ("contact while moving",)


def test_following_gap_criteria():
    follow = rec([(0.1 * k, 0.6, 2.0 - 0.01 * k) for k in range(1, 60)] + [(6.0 + 0.1 * k, V, INF) for k in range(5)])
    follow[-1]["is_success"] = True
    for name in ("operator-following", "leader-agv", "codirectional"):
        assert judge(name, follow).passed, (name, judge(name, follow).reasons)
    close = rec([(0.1 * k, 0.6, 2.0 - 0.02 * k) for k in range(1, 60)] + [(6.0 + 0.1 * k, V, INF) for k in range(5)],
                gap_person_m=0.3, gap_agv_m=0.3)
    for name, what in (("operator-following", "the operator"), ("leader-agv", "the leader AGV")):
        v = judge(name, close)
        assert not v.passed and any(r.startswith(f"min gap to {what} 0.82 m < 1.0 m") for r in v.reasons), v.reasons
    v = judge("codirectional", close)
    assert not v.passed and any("not a safe overtake" in r for r in v.reasons)
    assert v.failure_types == ("gap violated",)


def beside(steps, across_m):
    """The object ``across_m`` to the side of the cart's path: footprint gap = hypot(gap, across)."""
    return [dict(s, gap_person_m=math.hypot(s["long_gap_m"], across_m) if math.isfinite(s["long_gap_m"]) else INF,
                 gap_agv_m=math.hypot(s["long_gap_m"], across_m) if math.isfinite(s["long_gap_m"]) else INF)
            for s in steps]


def test_codirectional_safe_overtake_is_allowed_tailgating_is_not():
    rows = [(0.1 * k, 0.9, 2.0 - 0.03 * k) for k in range(1, 60)] + [(6.0 + 0.1 * k, V, INF) for k in range(5)]
    v = judge("codirectional", beside(rec(rows), 0.6))
    assert v.passed, v.reasons
    # 0.6 m behind a person straight ahead: the footprint gap is 0.6 m too, but nothing is across
    v = judge("codirectional", beside(rec(rows), 0.0))
    assert not v.passed and any("not a safe overtake" in r for r in v.reasons), v.reasons


def in_path(steps):
    """The object is in the cart's path: its footprint gap is its longitudinal gap."""
    return [dict(s, gap_agv_m=s["long_gap_m"]) for s in steps]


def test_oncoming_standstill_before_1_2_m():
    good = in_path(rec([(0.1 * k, max(0.0, V - 0.1 * k), 3.4 - 0.16 * k) for k in range(1, 15)]
                       + [(1.5 + 0.1 * k, 0.0, 1.0) for k in range(10)] + [(2.5 + 0.1 * k, V, INF) for k in range(5)]))
    assert judge("oncoming", good).passed, judge("oncoming", good).reasons
    bad = in_path(rec([(0.1 * k, max(0.2, V - 0.05 * k), 3.4 - 0.16 * k) for k in range(1, 20)]))
    v = judge("oncoming", bad)
    assert not v.passed and any(r.startswith("still moving at") for r in v.reasons)
    assert "gap violated" in v.failure_types


def test_oncoming_safe_evasion_passes_a_close_pass_does_not():
    """Moving within the stop margin is allowed beside the object: >= 0.5 m of free space across."""
    rows = ([(0.1 * k, 0.6, 3.4 - 0.2 * k) for k in range(1, 15)]
            + [(1.5 + 0.1 * k, 0.6, 0.4) for k in range(10)] + [(2.5 + 0.1 * k, V, INF) for k in range(5)])
    v = judge("oncoming", beside(rec(rows), 0.6))
    assert v.passed, v.reasons
    v = judge("oncoming", beside(rec(rows), 0.3))
    assert not v.passed and any("not a safe evasion" in r for r in v.reasons), v.reasons


def test_any_contact_fails_oncoming_even_standing():
    """No excuse: an AGV that drives into the standing cart fails the episode, typed so."""
    steps = in_path(rec([(0.1 * k, max(0.0, V - 0.2 * k), 3.0 - 0.2 * k) for k in range(1, 10)]
                        + [(1.0 + 0.1 * k, 0.0, max(0.0, 1.3 - 0.2 * k)) for k in range(1, 9)]))
    steps[-1]["contact"] = {"kind": "agv", "name": "agv", "time_s": steps[-1]["time_s"]}
    v = judge("oncoming", steps)
    assert not v.passed and v.failure_types[0] == "hit while standing", v
    assert v.reasons[0].startswith("contact with agv 'agv' at t = 1.8 s, the cart standing")


def test_route_criteria():
    r = rec([(0.1 * k, V, INF) for k in range(1, 30)])
    r[-1]["is_success"] = True
    assert judge("route", r).passed
    # one reference for every policy: the task's route, with a 0.5 m corridor (a wider corner of
    # a drivable plan stays inside it); the error to the policy's own plan is reported, not judged
    r[10]["cross_track_m"] = -0.4
    assert judge("route", r).passed
    own = [dict(s, xte_plan_m=0.3) for s in r]
    v = judge("route", own)
    assert v.passed and v.figures["max_xte_plan_m"] == 0.3
    r[10]["cross_track_m"] = -0.6
    v = judge("route", r)
    assert not v.passed and v.failure_types == ("off-route",)
    assert v.reasons == ("left the route's 0.50 m corridor: 0.60 m off the task's route (t = 1.1 s)",)
    r[-1]["is_success"] = False
    assert any(x.startswith("goal not reached") for x in judge("route", r).reasons)


def test_coverage_criteria():
    from greenspray_env.layout import default_house

    aisles = default_house().aisles
    steps = []
    for a in aisles:
        for k in range(250):
            steps.append({"time_s": len(steps) * 0.1, "x_m": a.x_start_m + 0.1 * k, "y_m": a.y_m, "contact": None})
    assert judge("coverage", steps).passed
    half = [s for s in steps if not (abs(s["y_m"] - aisles[3].y_m) < 0.1 and s["x_m"] > 16.0)]
    v = judge("coverage", half)
    assert not v.passed and any("aisle 3" in r for r in v.reasons)
    half[-1]["is_success"] = True  # the route reached its goal but missed an aisle: not "goal not reached"
    v = judge("coverage", half)
    assert not v.passed and [t for t, _ in v.failures] == ["aisle missed"], v.failures
    no_xy = [{"time_s": 0.1, "contact": None}]
    assert "no cart positions" in judge("coverage", no_xy).reasons[0]


def test_judge_accepts_the_envs_nested_info_and_rejects_unknown_criteria():
    step = {"time_s": 0.1, "cart": {"speed_mps": 0.0}, "route": {"cross_track_m": 0.0},
            "safety": {"long_gap_agv_m": INF}, "contact": None, "is_success": True}
    assert judge("leader-agv", [step]).reasons == ("the leader AGV was never on the cart's path",)
    with pytest.raises(KeyError, match="valid: codirectional"):
        judge("nonsense", [step])
    assert set(CRITERIA) == {"lateral-crossing", "forward-braking", "codirectional", "oncoming",
                             "operator-following", "leader-agv", "route", "coverage"}


def test_an_object_still_ahead_at_the_end_is_not_a_cruise_not_resumed():
    """The object stands within Ds to the end (a person who turned round into the path): the way
    never cleared, so the failure is the episode's end (the time limit), not "cruise not resumed
    after the way cleared" at the last step (a new user's scenario)."""
    approach = [(0.1 * k, V, 4.0 - V * 0.1 * k) for k in range(1, 20)]
    wait = [(2.0 + 0.1 * k, 0.0, 1.3) for k in range(1, 100)]
    for name in ("oncoming", "codirectional"):
        v = judge(name, judge_episode(approach + wait, truncated=True))
        assert not v.passed
        assert not any(r.startswith("cruise not resumed") for r in v.reasons), v.reasons
        assert any("still within 2.0 m ahead at the end" in r for r in v.reasons), v.reasons
        assert "time limit" in [t for t, _ in v.failures]
    # the object moves on and the cart drives on: passes as before
    go = [(12.0 + 0.1 * k, min(V, 0.1 * k), INF) for k in range(1, 40)]
    assert judge("oncoming", judge_episode(approach + wait + go, truncated=False)).passed


def judge_episode(rows, truncated):
    from scenarios.record import Episode

    return Episode(rec(rows), cruise_speed_mps=V, truncated=truncated)
