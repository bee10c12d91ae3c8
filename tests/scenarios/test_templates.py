"""Scenario templates on generated layouts: every situation still happens with the bundled file's
timing (the rules of test_conflicts.py), and a scenario file can ask for a generated layout."""

import math

import numpy as np
import pytest

import scenarios
from greenspray_env import GreenhouseEnv
from greenspray_env.procedural import generate_layout
from scenarios.templates import TemplateError, place
from tests.scenarios.drivers import drive

ACTOR_TEMPLATES = ("lateral-crossing", "forward-braking", "codirectional", "oncoming", "operator-following",
                   "leader-agv")
CRUISE = 4.0 / 3.6


def _first(rec, pred):
    return next((r for r in rec if pred(r)), None)


def _last_in_path(rec, key):
    return max(r["time_s"] for r in rec if math.isfinite(r[key]))


def _placed(template, n_layouts):
    """(layout seed, scenario) for the first ``n_layouts`` layouts the template places on."""
    out, seed = [], 0
    while len(out) < n_layouts:
        try:
            out.append((seed, place(template, generate_layout(seed))))
        except TemplateError:
            pass
        seed += 1
        assert seed < 3 * n_layouts + 5, f"{template} places on too few generated layouts"
    return out


def _timing_rules(name, blind, careful):
    """The per-scenario rules of test_conflicts.py."""
    if name == "lateral-crossing":
        g0 = _first(blind, lambda r: math.isfinite(r["long_gap_person_m"]))["long_gap_person_m"]
        assert 2.0 < g0 <= 3.4
        assert 0.7 <= _first(blind, lambda r: r["long_gap_person_m"] <= 2.0)["time_s"] <= 1.3
        assert 2.5 <= _last_in_path(careful, "long_gap_person_m") <= 3.1
    elif name == "forward-braking":
        assert 1.4 <= _first(blind, lambda r: r["long_gap_m"] <= 2.0)["time_s"] <= 2.6
        assert min(r["speed_mps"] for r in careful) <= 0.05
    elif name == "codirectional":
        assert _first(blind, lambda r: math.isfinite(r["long_gap_person_m"]))["time_s"] <= 1.3
        assert _first(blind, lambda r: r["long_gap_person_m"] < 1.0) is not None
        assert max(r["speed_mps"] for r in careful[150:]) >= 0.9 * CRUISE
    elif name == "oncoming":
        assert _first(careful, lambda r: r["speed_mps"] <= 0.05)["time_s"] <= 2.5
    elif name == "operator-following":
        assert _first(blind, lambda r: r["long_gap_person_m"] < 1.0)["time_s"] < 4.2
        assert _first(careful, lambda r: r["long_gap_person_m"] <= 2.0)["time_s"] <= 1.5
        assert 4.4 <= _last_in_path(careful, "long_gap_person_m") <= 6.2
    elif name == "leader-agv":
        assert _first(blind, lambda r: r["long_gap_agv_m"] < 1.0)["time_s"] < 9.0
        speeds = np.array([r["speed_mps"] for r in careful])
        assert speeds.min() <= 0.05 and speeds[-50:].max() >= 0.8


def _check_conflict(name, layout_seed, sc, seed):
    env = GreenhouseEnv(episodes=sc)
    blind = drive(env, "blind", seed=seed)
    hit = _first(blind, lambda r: r["contact"])
    where = f"{name} on layout {layout_seed}, seed {seed}"
    if name == "lateral-crossing" and hit is None:
        gap = min(min(r["gap_person_m"], r["gap_agv_m"]) for r in blind)
        assert gap < 0.5, f"{where}: a blind cart passes the person at {gap:.2f} m"
    else:
        assert hit is not None, f"{where}: a blind cart at cruise speed never touches the actor"
        assert hit["contact"]["kind"] in ("person", "agv"), f"{where}: {hit['contact']}"
    assert not scenarios.judge(sc, blind, env.episode).passed
    careful = drive(env, "careful", seed=seed)
    v = scenarios.judge(sc, careful, env.episode)
    assert v.passed, f"{where}: the careful driver fails: {v.reasons}"
    _timing_rules(name, blind, careful)
    if name == "oncoming":
        rec = drive(env, "hold", seed=seed)
        assert rec[0]["long_gap_m"] < 4.0 and min(r["long_gap_m"] for r in rec) < 2.0
        assert not any(r["contact"] for r in rec)


@pytest.mark.parametrize("name", ACTOR_TEMPLATES)
def test_every_actor_template_produces_its_conflict_on_generated_layouts(name):
    for layout_seed, sc in _placed(name, 3):
        _check_conflict(name, layout_seed, sc, seed=layout_seed)


@pytest.mark.slow
@pytest.mark.parametrize("name", ACTOR_TEMPLATES)
def test_every_actor_template_produces_its_conflict_on_20_generated_layouts(name):
    for layout_seed, sc in _placed(name, 20):
        _check_conflict(name, layout_seed, sc, seed=layout_seed)


@pytest.mark.parametrize("name", ["route", "coverage"])
def test_route_and_coverage_routes_are_drivable_and_reach_every_aisle(name):
    for layout_seed, sc in _placed(name, 4):
        assert np.abs(sc.route.curvature_per_m).max() <= 1.0 / 1.13 + 1e-6, layout_seed
        lay = sc.layout
        if name == "route":
            gx, gy = sc.route.goal_xy
            assert any(a.contains(gx, gy) for a in lay.aisles)
        else:  # the route itself covers every aisle
            steps = [{"time_s": 0.1 * k, "x_m": x, "y_m": y, "contact": None} for k, (x, y) in enumerate(sc.route.xy)]
            v = scenarios.judge(sc, steps, sc.nominal())
            assert v.passed, (layout_seed, v.reasons)


def test_a_layout_without_named_places_takes_the_aisle_templates_and_names_what_the_others_need():
    from greenspray_env import default_house

    for name in ("forward-braking", "leader-agv"):
        assert place(name, default_house()).layout == default_house()
    with pytest.raises(TemplateError, match="it needs an aisle at least 2.4 m wide"):
        place("codirectional", default_house())  # its aisles are 1.6 m
    for name in ("lateral-crossing", "oncoming", "operator-following", "route"):
        with pytest.raises(TemplateError, match="it needs a .*stretch"):
            place(name, default_house())


def test_coverage_refuses_dead_end_aisles():
    seed = next(s for s in range(60) if any(p.kind == "dead_end" for p in generate_layout(s).places))
    with pytest.raises(TemplateError, match="dead-end aisles"):
        place("coverage", generate_layout(seed))


def test_a_scenario_file_can_ask_for_a_generated_layout(tmp_path):
    text = (scenarios.loader._data_dir() / "forward-braking.toml").read_text()
    f = tmp_path / "fb.toml"
    f.write_text(text.replace("[cart]", "[layout]\ngenerator = { seed = 7, n_beds = [4, 6] }\n\n[cart]", 1))
    sc = scenarios.load(f)
    from greenspray_env.procedural import LayoutSpec, spec_from_mapping

    assert sc.layout == generate_layout(7, spec_from_mapping({"n_beds": [4, 6]}))
    assert spec_from_mapping({"n_beds": [4, 6]}) != LayoutSpec()
    env = scenarios.make_env(str(f))
    env.reset(seed=0)
    f.write_text(text.replace("[cart]", "[layout]\ngenerator = { seed = 7, hall_size = 3 }\n\n[cart]", 1))
    with pytest.raises(scenarios.ScenarioError, match="layout.generator: unknown LayoutSpec field"):
        scenarios.load(f)
    f.write_text(text.replace("[cart]", "[layout]\nn_beds = 4\ngenerator = { seed = -1 }\n\n[cart]", 1))
    with pytest.raises(scenarios.ScenarioError, match="not allowed beside layout.generator"):
        scenarios.load(f)
    # every problem of the table at once: the seed, an unknown field, a bad range (an int is not one)
    f.write_text(text.replace("[cart]", "[layout]\ngenerator = { seed = -1, n_bed = 5, n_beds = 5 }\n\n[cart]", 1))
    with pytest.raises(scenarios.ScenarioError) as e:
        scenarios.load(f)
    assert [p.split(":")[0] for p in e.value.problems] == ["layout.generator.seed", "layout.generator",
                                                           "layout.generator"]
    assert "['n_bed']" in e.value.problems[1] and "n_beds = 5 must be a range" in e.value.problems[2]
    assert "[5, 5] in a scenario file" in e.value.problems[2]
