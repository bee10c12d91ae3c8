"""The one record module: contact typed by who was moving, thresholds from the episode's own
SafetyConfig, the readings the criteria and the table share, and no threshold written twice."""

import ast
import math
from pathlib import Path

import numpy as np
import pytest

import scenarios
from greenspray_env.safety import SafetyConfig
from scenarios.record import CriteriaConfig, Episode, episode_from_env, trace_row

ROOT = Path(__file__).parents[2]
DATA = ROOT / "scenarios" / "data"


def _hold(env, seed=0):
    """Brake hard from the first step and hold still; the trace rows and the episode that ran."""
    _, info = env.reset(seed=seed)
    rows, term, trunc = [], False, False
    while not (term or trunc):
        _, r, term, trunc, info = env.step(np.array([-1.0, 0.0], dtype=np.float32))
        rows.append(trace_row(info, r))
        if len(rows) >= env.unwrapped.episode.meta["episode_length_s"] * 10:
            trunc = True
    return rows, episode_from_env(rows, env, truncated=trunc and not term)


def test_an_agv_driving_into_the_standing_cart_fails_oncoming_as_hit_while_standing(tmp_path):
    """Issue 13: the oncoming AGV that does not turn away hits a cart that stopped in time; that
    used to be excused ("not the cart's doing"); any contact fails, typed "hit while standing"."""
    text = (DATA / "oncoming.toml").read_text()
    text = text.replace("route = [[2.2, 7.5], [2.2, 6.0], [8.0, 6.0]]", "route = [[2.2, 7.5], [2.2, 1.5]]")
    assert "[2.2, 1.5]" in text
    path = tmp_path / "no-turn.toml"
    path.write_text(text)
    sc = scenarios.load(path)
    env = scenarios.make_env(sc)
    rows, ep = _hold(env)
    c = ep.contact()
    assert c is not None and c.kind == "agv" and c.standing, c
    v = scenarios.judge(sc, ep)
    assert not v.passed
    assert v.failure_types[0] == "hit while standing"
    assert v.reasons[0].startswith(f"contact with agv 'agv' at t = {c.time_s:.1f} s, the cart standing")
    # the stop itself was in time: it is the contact alone that fails it
    assert not any(r.startswith("still moving") for r in v.reasons)


def test_thresholds_come_from_the_episodes_own_safety_config():
    env = scenarios.make_env("forward-braking", safety={"stop_margin_m": 1.5, "following_gap_m": 1.2})
    rows, ep = _hold(env)
    assert ep.safety.stop_margin_m == 1.5 and ep.safety.following_gap_m == 1.2
    assert ep.cruise_speed_mps == env.unwrapped.episode.cruise_speed_mps
    # the same hand-made stop at 1.3 m passes at the paper's 1.2 m and fails at 1.4 m
    steps = [dict(s, speed_mps=0.0, long_gap_m=1.3) for s in rows[:30]]
    ok = scenarios.judge("forward-braking", steps)
    assert ok.passed, ok.reasons
    strict = scenarios.judge("forward-braking", steps, safety=SafetyConfig(stop_margin_m=1.4))
    assert not strict.passed and "stopped with a gap of 1.30 m < 1.4 m" in strict.reasons[0]
    # a record read back carries its thresholds as a mapping
    assert Episode(steps, safety={"stop_margin_m": 1.4, "unknown": 1}).safety.stop_margin_m == 1.4


def test_one_onset_definition_for_the_verdict_and_the_table():
    from harness.metrics import summarise

    V = 4.0 / 3.6
    rows, g, v = [], 3.1, V
    for k in range(1, 40):
        if g <= 2.1:
            v = max(0.3, v - 0.1)
        g -= v * 0.1
        rows.append({"time_s": 0.1 * k, "speed_mps": v, "long_gap_m": g, "long_gap_person_m": g,
                     "cross_track_m": 0.0, "contact": None, "is_success": False})
    rows += [dict(rows[-1], time_s=4.0 + 0.1 * k, speed_mps=V, long_gap_m=math.inf, long_gap_person_m=math.inf)
             for k in range(5)]
    ep = Episode(rows)
    verdict = scenarios.judge("lateral-crossing", ep)
    figures = summarise(ep)
    assert verdict.figures["decel_onset_gap_m"] == figures["decel_gap_m"] == ep.onset(ep.long_gap()).gap_m
    assert 2.0 <= figures["decel_gap_m"] <= 2.2


def test_stuck_and_time_limit_are_told_apart():
    still = [{"time_s": 0.1 * k, "speed_mps": 0.0, "long_gap_agv_m": 1.5 if k < 20 else math.inf,
              "long_gap_m": 1.5 if k < 20 else math.inf, "cross_track_m": 0.0, "contact": None,
              "is_success": False, "progress": 0.3} for k in range(1, 80)]
    v = scenarios.judge("leader-agv", Episode(still, truncated=True))
    assert "stuck" in v.failure_types
    slow = [dict(s, speed_mps=0.2) for s in still]
    v = scenarios.judge("leader-agv", Episode(slow, truncated=True))
    assert "time limit" in v.failure_types and "stuck" not in v.failure_types


def _float_constants(path: Path) -> set[float]:
    """Numbers a module compares with, or gives as defaults: where a threshold would be written."""
    tree = ast.parse(path.read_text())
    spots: list[ast.AST] = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Compare):
            spots += [n.left, *n.comparators]
        elif isinstance(n, ast.arguments):
            spots += [*n.defaults, *[d for d in n.kw_defaults if d is not None]]
        elif isinstance(n, ast.AnnAssign) and n.value is not None:
            spots.append(n.value)
        elif isinstance(n, ast.Assign) and isinstance(n.value, ast.Constant):
            spots.append(n.value)
    return {c.value for c in spots if isinstance(c, ast.Constant) and isinstance(c.value, float)}


def test_no_threshold_is_written_twice_in_the_judging_code():
    """Each threshold's number lives in one place: SafetyConfig (the paper's and the standstill) or
    CriteriaConfig (the readings that are ours). The criteria, the metrics and the report hold
    none of them."""
    thresholds = {f: getattr(SafetyConfig(), f) for f in ("safety_distance_m", "stop_margin_m", "following_gap_m",
                                                          "standstill_mps")}
    thresholds.update({k: v for k, v in vars(CriteriaConfig()).items() if k != "near_miss_m"})
    values = {v for v in thresholds.values() if v != 0.5} | {0.15, 0.05}
    for mod in ("scenarios/criteria.py", "harness/metrics.py", "harness/report.py"):
        found = _float_constants(ROOT / mod) & values
        assert not found, f"{mod} writes threshold number(s) {sorted(found)}: read them from the record's configs"
    src = (ROOT / "scenarios" / "record.py").read_text()
    for name in ("onset_tolerance_m", "route_corridor_m", "near_miss_m", "resume_fraction"):
        assert src.count(f"    {name}: float =") == 1


def test_a_record_needs_steps():
    with pytest.raises(ValueError, match="at least one step"):
        Episode([])
