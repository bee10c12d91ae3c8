"""Layouts whose beds run along y (a house turned 90 degrees) and float-noise-tolerant validation."""

import math

import numpy as np
import pytest

import scenarios
from greenspray_env import Aisle, Box, GreenhouseEnv, Layout, LayoutError, build_layout, default_house
from greenspray_env.cart import controls_to_action


def turned_by_hand() -> Layout:
    """The default house written by hand with its beds along y: 14.6 m wide (x), 32 m long (y)."""
    beds, aisles, pillars = [], [], []
    for i in range(5):
        xc = 1.6 * (i + 1) + 1.0 * (i + 0.5)
        beds.append(Box(xc, 16.0, 1.0, 24.0, name=f"bed{i}"))
        pillars += [Box(xc, 0.5, 0.3, 0.3, name=f"pillar_s{i}"), Box(xc, 31.5, 0.3, 0.3, name=f"pillar_n{i}")]
    for i in range(6):
        aisles.append(Aisle(1.6 * (i + 0.5) + 1.0 * i, 4.0, 28.0, 1.6, axis="y"))
    return Layout(14.6, 32.0, tuple(beds), tuple(aisles), tuple(pillars), depot=Box(0.8, 2.0, 1.2, 1.6, name="depot"))


def test_a_turned_house_is_the_default_house_transposed():
    lay = turned_by_hand()
    assert lay.beds_along == "y"
    assert lay.depot_pose() == (0.8, 2.0, 0.5 * math.pi)
    t = default_house().transposed()
    assert build_layout(beds_along="y") == t
    assert np.allclose([b.polygon().bounds for b in t.beds], [b.polygon().bounds for b in lay.beds])
    assert np.allclose([a.centreline for a in t.aisles], [a.centreline for a in lay.aisles])
    a = lay.aisles[1]
    assert np.allclose(a.centreline, ((3.4, 4.0), (3.4, 28.0)))
    assert list(a.contains([3.4, 3.4, 4.3, 3.4], [10.0, 3.0, 10.0, 28.0])) == [True, False, False, True]
    with pytest.raises(AttributeError, match="runs along y"):
        _ = a.y_m
    assert default_house().aisles[0].y_m == 0.8  # the along-x names still work


def test_mixed_aisle_axes_and_bad_axis_are_refused():
    lay = turned_by_hand()
    with pytest.raises(LayoutError, match="both x and y"):
        Layout(14.6, 32.0, lay.beds, (*lay.aisles, Aisle(1.0, 0.0, 3.0, 1.6)))
    with pytest.raises(LayoutError, match="axis must be"):
        Aisle(1.0, 0.0, 3.0, 1.6, axis="z")
    with pytest.raises(LayoutError, match="beds_along"):
        build_layout(beds_along="diagonal")


def test_validation_forgives_float_noise_but_not_a_real_overhang():
    noisy = 14.600000000000001
    bed = Box(16.0, noisy - 0.5, 24.0, 1.0, name="flush")
    Layout(32.0, 14.6, (bed,), ())  # flush with the wall to within float noise: fine
    with pytest.raises(LayoutError, match="'out' .* is not inside the hall"):
        Layout(32.0, 14.6, (Box(16.0, 14.6 - 0.49, 24.0, 1.0, name="out"),), ())
    touching = (Box(4.0, 2.0, 2.0, 1.0, name="a"), Box(6.0 + 1e-12, 2.0, 2.0, 1.0, name="b"))
    Layout(32.0, 14.6, touching, ())  # neighbours that touch do not overlap


def _drive_route(env, seed=0, steps=400):
    """A pure-pursuit cruise along the env's route (obstacles ignored); the record of cart poses."""
    obs, info = env.reset(seed=seed)
    cfg = env.cart_config
    poses = []
    for _ in range(steps):
        c = info["cart"]
        tx, ty, _, _ = env.route.sample(info["route"]["s_m"] + 1.2)
        alpha = math.atan2(ty - c["y_m"], tx - c["x_m"]) - c["heading_rad"]
        steer = math.atan2(2 * cfg.wheelbase_m * math.sin(alpha), max(math.hypot(tx - c["x_m"], ty - c["y_m"]), 0.3))
        ua, us = controls_to_action(2.0 * (1.11 - c["speed_mps"]), steer, cfg)
        obs, _, term, trunc, info = env.step(np.array([ua, us], dtype=np.float32))
        poses.append((c["x_m"], c["y_m"]))
        if term or trunc:
            break
    return info, np.array(poses)


def test_env_on_a_turned_house_drives_the_aisle_and_sees_the_mirrored_world():
    kw = dict(sensors={"n_beams": 64}, start_jitter=(0.0, 0.0, 0.0))
    turned = GreenhouseEnv(layout=turned_by_hand(), route=[(0.8, 2.0), (0.8, 27.5)], **kw)
    plain = GreenhouseEnv(layout=default_house(), route=[(2.0, 0.8), (27.5, 0.8)], **kw)
    obs_t, info_t = turned.reset(seed=3)
    obs_p, _ = plain.reset(seed=3)
    assert info_t["cart"]["heading_rad"] == pytest.approx(0.5 * math.pi)
    n = 64
    # x and y swapped mirrors the world: the beam at angle +a in one is the beam at -a in the other
    mirrored = obs_p[:n][(-np.arange(n)) % n]
    assert obs_t[:n] == pytest.approx(mirrored, abs=1e-5)
    assert obs_t[:n].min() < 0.2  # the beds beside the aisle are seen
    info, poses = _drive_route(turned)
    assert info["is_success"] and info["contact"] == {}
    assert np.abs(poses[:, 0] - 0.8).max() < 0.05  # straight up the aisle
    assert poses[-1, 1] > 27.0


def test_env_on_a_turned_house_reports_a_contact_with_its_beds():
    """Along aisle 0 (a route into a bed is refused, as a scenario file's is), steering right into bed0."""
    env = GreenhouseEnv(layout=turned_by_hand(), route=[(0.8, 2.0), (0.8, 27.5)], start_jitter=(0.0, 0.0, 0.0))
    env.reset(seed=0)
    for _ in range(200):
        _, _, term, _, info = env.step(np.array([0.5, -0.3], dtype=np.float32))
        if term:
            break
    assert info["contact"] and (info["contact"]["kind"], info["contact"]["name"]) == ("bed", "bed0")


def test_coverage_criteria_count_aisles_along_y():
    lay = turned_by_hand()
    steps = []
    for a in lay.aisles:
        for k in range(241):
            steps.append({"time_s": len(steps) * 0.1, "x_m": a.centre_m, "y_m": 4.0 + 0.1 * k, "contact": None})

    class Ep:
        layout = lay
        cruise_speed_mps = 4.0 / 3.6

    assert scenarios.judge("coverage", steps, Ep()).passed
    half = [s for s in steps if not (abs(s["x_m"] - lay.aisles[3].centre_m) < 0.1 and s["y_m"] > 16.0)]
    v = scenarios.judge("coverage", half, Ep())
    assert not v.passed and "aisle 3 (x = 8.6 m)" in " ".join(v.reasons)


def test_scenario_file_can_turn_the_house(tmp_path):
    text = (scenarios.loader._data_dir() / "forward-braking.toml").read_text()
    data = scenarios.loader.tomllib.loads(text)
    data["layout"] = {"beds_along": "y"}
    data["cart"].update(start_x_m=3.4, start_y_m=6.0, start_heading_deg=90.0)
    data["route"]["waypoints"] = [[3.4, 5.0], [3.4, 27.5]]
    data["actors"][0]["route"] = [[3.4, 10.84], [3.4, 27.5]]
    data["actors"][0]["offset_y_range_m"] = data["actors"][0].pop("offset_x_range_m")
    sc = scenarios.parse(data)
    assert sc.layout.beds_along == "y"
    data["layout"] = {"beds_along": "z"}
    with pytest.raises(scenarios.ScenarioError, match="layout.beds_along: must be 'x' or 'y'"):
        scenarios.parse(data)
