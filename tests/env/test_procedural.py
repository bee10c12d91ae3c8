"""The layout generator: valid houses or a typed error, bit-for-bit determinism, the features it
promises, and the reachability check it validates with."""

import math
import pickle
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from greenspray_env import Box, CartConfig, build_layout, default_house
from greenspray_env.layout import Layout
from greenspray_env.procedural import LayoutSpec, LayoutSpecError, generate_layout, spec_from_mapping
from greenspray_env.reachability import check_reachability

FLOOR = CartConfig().width_m + 0.15


def assert_valid(lay: Layout) -> None:
    assert lay.problems() == []
    assert check_reachability(lay).ok
    assert min(a.width_m for a in lay.aisles) >= FLOOR - 1e-9
    names = {p.name for p in lay.places}
    assert "depot" in names
    for i in range(len(lay.aisles)):
        assert {f"aisle{i}.entry", f"aisle{i}.exit"} <= names
    assert any(p.kind == "stretch" for p in lay.places)


@st.composite
def spec_fields(draw):
    """LayoutSpec keyword arguments, possible and impossible ones."""
    lo_w = draw(st.floats(6.0, 30.0))
    lo_l = draw(st.floats(12.0, 50.0))
    n_lo = draw(st.integers(1, 8))
    aisle_lo = draw(st.floats(0.9, 1.6))
    h = draw(st.floats(2.0, 5.0))
    return dict(
        hall_length_m=(lo_l, lo_l + draw(st.floats(0.0, 20.0))),
        hall_width_m=(lo_w, lo_w + draw(st.floats(0.0, 10.0))),
        n_beds=(n_lo, n_lo + draw(st.integers(0, 5))),
        aisle_width_m=(aisle_lo, aisle_lo + draw(st.floats(0.0, 0.8))),
        headland_width_m=(h, h + draw(st.floats(0.0, 1.5))),
        dead_end_probability=draw(st.floats(0.0, 1.0)),
        partition_probability=draw(st.floats(0.0, 1.0)),
        blocked_headland_probability=draw(st.floats(0.0, 1.0)),
        beds_along_y_probability=draw(st.floats(0.0, 1.0)),
        max_attempts=6,
    )


SPEC_FIELDS = {"hall_width_m", "n_beds", "bed_width_m", "aisle_width_m", "hall_length_m", "headland_width_m",
               "min_bed_length_m", "max_attempts", "wide_aisles", "side_aisle_width_m", "wide_aisle_width_m"}


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), kw=st.one_of(st.none(), spec_fields()))
def test_random_seed_and_spec_give_a_valid_layout_or_a_typed_error(seed, kw):
    try:
        lay = generate_layout(seed, None if kw is None else LayoutSpec(**kw))
    except LayoutSpecError as e:
        assert kw is not None, "the default spec must always generate"
        assert "impossible LayoutSpec" in str(e) and e.fields and set(e.fields) <= SPEC_FIELDS
        return
    assert_valid(lay)


def test_same_seed_same_layout_bit_for_bit_and_it_pickles():
    a, b = generate_layout(11), generate_layout(11)
    assert a == b
    assert pickle.loads(pickle.dumps(a)) == a
    assert generate_layout(12) != a
    spec = replace(LayoutSpec(), dead_end_probability=1.0)
    assert generate_layout(11, spec) == generate_layout(11, spec) != a


@pytest.mark.parametrize(("kw", "field"), [
    ({"hall_length_m": (200000.0, 200000.0)}, "hall_length_m"),  # loaded in 37 s and 4.6 GB
    ({"hall_width_m": (10.0, 301.0)}, "hall_width_m"),
    ({"n_beds": (3, 101)}, "n_beds"),
    ({"headland_clutter": (0, 201)}, "headland_clutter"),
    ({"max_attempts": 10**9}, "max_attempts"),
])
def test_a_spec_beyond_the_layout_limits_is_refused_by_name(kw, field):
    """A trial's scenario file asked for a 200 km hall: it was built, in 37 s and 4.6 GB."""
    with pytest.raises(LayoutSpecError, match=field) as e:
        spec_from_mapping({k: list(v) if isinstance(v, tuple) else v for k, v in kw.items()})
    assert field in e.value.fields
    lay = generate_layout(7, LayoutSpec(hall_length_m=(300.0, 300.0)))  # at the limit: built
    assert max(lay.hall_length_m, lay.hall_width_m) == 300.0


def test_impossible_specs_name_the_range_at_fault():
    with pytest.raises(LayoutSpecError, match="hall_width_m") as e:
        LayoutSpec(hall_width_m=(5.0, 6.0), n_beds=(8, 10))
    assert "hall_width_m" in e.value.fields
    with pytest.raises(LayoutSpecError, match=r"aisle_width_m = \(0.9, 1.2\) goes below"):
        LayoutSpec(aisle_width_m=(0.9, 1.2))
    with pytest.raises(LayoutSpecError, match="min_bed_length_m"):
        LayoutSpec(hall_length_m=(10.0, 14.0))
    with pytest.raises(LayoutSpecError, match="low <= high"):
        LayoutSpec(bed_width_m=(1.5, 1.0))
    with pytest.raises(LayoutSpecError, match="probability"):
        LayoutSpec(dead_end_probability=1.5)
    with pytest.raises(LayoutSpecError, match="no valid layout in 3 draws") as e:
        generate_layout(0, LayoutSpec(headland_width_m=(1.0, 1.2), max_attempts=3))
    assert "headland_width_m" in e.value.fields
    with pytest.raises(LayoutSpecError, match="unknown LayoutSpec field"):
        spec_from_mapping({"hall_size": [1, 2]})
    assert spec_from_mapping({"n_beds": [4, 4]}).n_beds == (4, 4)
    with pytest.raises(ValueError, match="seed must be"):
        generate_layout(-1)


def test_the_generator_makes_every_feature_it_promises():
    lays = [generate_layout(s) for s in range(40)]
    assert {lay.beds_along for lay in lays} == {"x", "y"}
    assert any(p.kind == "dead_end" for lay in lays for p in lay.places)
    assert any(lay.walls for lay in lays)  # partitions
    assert any(c.name == "blocked_headland" for lay in lays for c in lay.clutter)
    assert any(c.name.startswith("crate_mouth") for lay in lays for c in lay.clutter)
    assert any(c.name.startswith(("tray_stack", "trolley", "crate_")) for lay in lays for c in lay.clutter)
    assert sum(bool(lay.pillars) for lay in lays) >= 20
    widths = [a.width_m for lay in lays for a in lay.aisles]
    assert min(widths) < 1.15 and max(widths) > 2.4
    assert all(len({a.width_m for a in lay.aisles}) > 1 for lay in lays)  # per-aisle widths
    sizes = [(lay.hall_length_m, lay.hall_width_m) for lay in lays]
    assert len(set(sizes)) == 40
    for lay in lays[:10]:
        assert_valid(lay)


def test_reachability_finds_a_blocked_aisle_and_a_depot_in_a_bed():
    assert check_reachability(default_house()).ok
    assert check_reachability(default_house().transposed()).ok
    lay = build_layout(clutter=[Box(16.0, default_house().aisles[3].y_m, 0.6, 0.6, name="crate")])
    r = check_reachability(lay)
    assert r.depot_free and not r.reached[3] and all(r.reached[i] for i in (0, 1, 2, 4, 5))
    assert "aisle 3" in r.problems()[0]
    bad = replace(default_house(), depot=Box(3.8, 2.1, 0.3, 0.3, name="depot"))  # the cart would poke into bed0
    assert not check_reachability(bad).depot_free
    # a narrow headland with pillars leaves no room to turn at 1.13 m
    r = check_reachability(build_layout(headland_width_m=2.0))
    assert not r.ok


def test_places_lie_where_they_say():
    for seed in range(8):
        lay = generate_layout(seed)
        for p in lay.places:
            if p.kind == "stretch":
                (x0, y0), (x1, y1) = p.points
                assert math.hypot(x1 - x0, y1 - y0) >= 4.0
                assert lay.segment_problem(p.points[0], p.points[1], radius_m=0.5 * CartConfig().width_m) is None
            elif p.name.startswith("aisle"):
                assert lay.point_problem(*p.points[0]) is None or p.kind == "dead_end"
        assert np.isfinite(lay.depot_pose()).all()


@pytest.mark.parametrize("value", [4, 4.0])
def test_a_single_number_for_a_range_says_a_range_is_needed(value):
    with pytest.raises(LayoutSpecError, match=r"n_beds = 4(\.0)? must be a range \(low, high\).*give \(4") as e:
        LayoutSpec(n_beds=value)
    assert e.value.fields == ["n_beds"]
    with pytest.raises(LayoutSpecError, match=r"hall_width_m = 20 must be a range"):
        spec_from_mapping({"hall_width_m": 20})


def test_an_unknown_field_and_a_bad_one_are_reported_together():
    with pytest.raises(LayoutSpecError) as e:
        spec_from_mapping({"n_bed": 5, "hall_width_m": [30, 10]})
    assert len(e.value.problems) == 2 and "unknown LayoutSpec field(s) ['n_bed']" in e.value.problems[0]
    assert e.value.problems[1].startswith("hall_width_m = (30, 10) must be a range")
    assert e.value.fields == ["n_bed", "hall_width_m"]


def test_n_beds_counts_the_beds_drawn_a_partition_takes_one():
    spec = LayoutSpec(n_beds=(12, 14))
    got = [generate_layout(s, spec) for s in (0, 3)]
    assert [(len(lay.beds), bool(lay.walls)) for lay in got] == [(11, True), (12, False)]
    assert all(12 <= len(lay.beds) + bool(lay.walls) <= 14 for lay in got)


def test_numpy_scalars_are_numbers_in_a_spec_and_in_build_layout():
    """A trial: LayoutSpec(n_beds=(np.int64(4), np.int64(6))) was refused as not whole numbers."""
    spec = LayoutSpec(n_beds=(np.int64(4), np.int64(6)), bed_width_m=(np.float32(1.0), 1.25),
                      dead_end_probability=np.float64(0.5), max_attempts=np.int64(60))
    assert spec == LayoutSpec(n_beds=(4, 6), bed_width_m=(1.0, 1.25), dead_end_probability=0.5)
    assert all(type(x) is int for x in spec.n_beds) and type(spec.max_attempts) is int
    with pytest.raises(LayoutSpecError, match="n_beds"):
        LayoutSpec(n_beds=(np.bool_(True), 3))  # a bool is no count, numpy's neither
    assert build_layout(n_beds=np.int64(4), bed_width_m=np.float32(1.0)) == build_layout(n_beds=4, bed_width_m=1.0)


PILLARS_DRAWN = dict(pillar_row_probability=1.0, pillars_aligned_probability=0.0)


@pytest.mark.parametrize("spacing", [0.0, 0.001, 0.1, 0.44])
def test_a_pillar_spacing_the_pillars_overlap_at_is_refused_up_front(spacing):
    """A trial: (0, 0) raised ZeroDivisionError in generate_layout, (0.001, 0.001) hung, (0.1, 0.1)
    failed every draw with a 230-line message naming headland_width_m and aisle_width_m."""
    with pytest.raises(LayoutSpecError, match=r"pillar_spacing_m = .* must be at least .* = 0.45 m") as e:
        LayoutSpec(pillar_spacing_m=(spacing, spacing), **PILLARS_DRAWN)
    assert e.value.fields == ["pillar_spacing_m", "pillar_size_m"]
    assert len(str(e.value).splitlines()) == 2
    # a spacing no pillar row draws stays as free as it was
    LayoutSpec(pillar_spacing_m=(spacing, spacing), pillars_aligned_probability=1.0)
    LayoutSpec(pillar_spacing_m=(spacing, spacing), pillar_row_probability=0.0)


def test_the_least_pillar_spacing_draws_and_a_row_is_bounded():
    import time

    t = time.perf_counter()
    lay = generate_layout(3, LayoutSpec(pillar_spacing_m=(0.45, 0.45), **PILLARS_DRAWN))
    assert time.perf_counter() - t < 5.0
    assert_valid(lay)
    assert len(lay.pillars) > 30
    with pytest.raises(LayoutSpecError, match=r"puts up to 3001 pillars in a row .* at most 700") as e:
        LayoutSpec(pillar_size_m=(0.01, 0.01), pillar_spacing_m=(0.1, 0.1), hall_width_m=(10.0, 300.0), **PILLARS_DRAWN)
    assert e.value.fields == ["pillar_spacing_m"]


def test_a_scenario_file_with_a_zero_pillar_spacing_is_a_scenario_error(tmp_path):
    from scenarios.loader import ScenarioError, load

    text = (Path(__file__).resolve().parents[2] / "scenarios" / "data" / "oncoming.toml").read_text()
    assert "[layout]" not in text
    f = tmp_path / "zero.toml"
    f.write_text(text + "\n[layout]\ngenerator = { seed = 3, pillar_spacing_m = [0.0, 0.0], "
                 "pillar_row_probability = 1.0, pillars_aligned_probability = 0.0 }\n")
    with pytest.raises(ScenarioError, match="pillar_spacing_m"):
        load(f)


def test_a_failed_spec_says_why_in_one_line_naming_the_cause():
    with pytest.raises(LayoutSpecError, match=r"no valid layout in 3 draws from seed 0: 3 failed because the house "
                                              r"was not a valid layout; the last of them: depot .* not inside") as e:
        generate_layout(0, LayoutSpec(headland_width_m=(1.0, 1.2), max_attempts=3))
    assert len(str(e.value).splitlines()) == 2
    assert e.value.fields == ["headland_width_m", "aisle_width_m", "max_attempts"]


@pytest.mark.parametrize("width", [20.0, 12.0, 17.25])
def test_a_fixed_hall_width_draws(width):
    """A trial: hall_width_m=(20.0, 20.0) drew on 0 of 5 seeds (drawn widths never summed to it)."""
    spec = LayoutSpec(hall_width_m=(width, width), max_attempts=20)
    for seed in range(3):
        lay = generate_layout(seed, spec)
        assert_valid(lay)
        across = lay.hall_width_m if lay.beds_along == "x" else lay.hall_length_m
        assert across == width
        assert lay == generate_layout(seed, spec)


def test_a_house_the_generator_drew_before_a_fixed_width_fit_existed_is_unchanged():
    lay = generate_layout(3, LayoutSpec(hall_width_m=(12.0, 12.0)))  # drawn by the first pass, as before
    assert (lay.hall_length_m, lay.hall_width_m, len(lay.beds)) == (12.0, 38.512, 3)
    assert [a.width_m for a in lay.aisles] == [1.948, 1.072, 3.361, 2.421]
    lay = generate_layout(7)
    assert (lay.hall_length_m, lay.hall_width_m, len(lay.beds)) == (30.771, 15.342, 4)


#: sha256 of repr(generate_layout(seed)) (first 16 hex digits), recorded before the search and the
#: depot were scaled to the cart (h_cart): the default cart's houses stay bit for bit as they were
_DEFAULT_CART_LAYOUTS = {0: "07f5bdfb6dd08ea7", 1: "27c704430e2c6b6f", 2: "f06f3f189dcde5c0", 7: "8834890e6980c11f",
                         42: "35edb8d6da975448"}


@pytest.mark.parametrize("seed", sorted(_DEFAULT_CART_LAYOUTS))
def test_the_default_carts_houses_are_unchanged_bit_for_bit(seed):
    import hashlib

    assert hashlib.sha256(repr(generate_layout(seed)).encode()).hexdigest()[:16] == _DEFAULT_CART_LAYOUTS[seed]
    assert hashlib.sha256(repr(generate_layout(seed, LayoutSpec(cart=CartConfig()))).encode()).hexdigest()[:16] \
        == _DEFAULT_CART_LAYOUTS[seed]


LONG_CART = CartConfig(width_m=1.3, length_m=1.9, wheelbase_m=1.2)  # a 1.71 m turning radius


def test_a_longer_cart_gets_houses_where_the_spec_has_room_for_it():
    """A trial: a 1.3 m x 1.9 m cart drew no house, whatever the widths: the depot stood 2.0 m back
    from the beds (its bumper 0.3 m short of them) and the search's 0.5 m steps turned less than a
    heading bin at its radius, so it never left the depot's aisle."""
    from greenspray_env.procedural import headland_for_cart_m

    need = headland_for_cart_m(LONG_CART)
    assert need == 5.2
    spec = LayoutSpec(cart=LONG_CART, aisle_width_m=(1.45, 1.9), headland_width_m=(need, need + 1.5))
    for seed in (0, 1):
        lay = generate_layout(seed, spec)
        assert min(a.width_m for a in lay.aisles) >= 1.45
        assert check_reachability(lay, LONG_CART).ok
        x, _, _ = lay.depot_pose() if lay.beds_along == "x" else lay.transposed().depot_pose()
        assert lay.headland_width_m - x - LONG_CART.front_from_rear_axle_m > 1.0  # the bumper clear of the beds
    # a 1.0 m x 1.4 m cart on the default headlands
    cart = CartConfig(width_m=1.0, length_m=1.4)
    assert check_reachability(generate_layout(0, LayoutSpec(cart=cart, aisle_width_m=(1.15, 1.9))), cart).ok


def test_a_headland_too_shallow_for_the_cart_says_what_to_widen_it_to():
    spec = LayoutSpec(cart=LONG_CART, aisle_width_m=(1.8, 2.2), headland_width_m=(4.0, 4.0), max_attempts=5)
    with pytest.raises(LayoutSpecError, match=r"needs headlands of about 5.2 m or more: widen headland_width_m to "
                                              r"\(5.2, 6.7\)") as e:
        generate_layout(0, spec)
    assert "headland_width_m" in e.value.fields
