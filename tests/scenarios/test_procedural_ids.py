"""The Procedural ids: templates on generated layouts, the train/test split, the layout_seed reset
option, pickling, and evaluate.py --layouts."""

import json
import pickle
import time

import gymnasium as gym
import numpy as np
import pytest

import greenspray_env  # noqa: F401
from greenspray_env.registration import PROCEDURAL_IDS, SCENARIO_IDS
from scenarios.procedural import SPLIT_SIZE, SPLITS, parse_placed_name, places, split_seed
from scenarios.templates import TEMPLATES


def _roll(env, seed, options=None, n=5):
    obs, info = env.reset(seed=seed, options=options)
    out = [obs]
    for _ in range(n):
        out.append(env.step(np.array([0.4, 0.2], dtype=np.float32))[0])
    return info, np.array(out)


def test_one_id_per_template_with_each_episodes_own_time_limit():
    assert sorted(name for name, _ in PROCEDURAL_IDS.values()) == sorted(TEMPLATES)
    for env_id, (name, steps) in PROCEDURAL_IDS.items():
        assert env_id.startswith("GreenSpray/Procedural") and gym.spec(env_id).max_episode_steps is None
        assert gym.spec(env_id).kwargs == {"template": name, "id_template": name, "time_limit": True}
        assert [steps] == [s for n, s in SCENARIO_IDS.values() if n == name]
    env = gym.make("GreenSpray/Procedural-v0", template="leader-agv", split="test")
    assert env.spec.id == "GreenSpray/Procedural-v0"
    env.reset(seed=0)
    assert env.unwrapped.episode.meta["template"] == "leader-agv"


BRAKE = np.array([-1.0, 0.0], dtype=np.float32)


def _steps_to_truncation(env, limit=5000):
    for k in range(1, limit):
        _, _, terminated, truncated, _ = env.step(BRAKE)
        assert not terminated
        if truncated:
            return k
    raise AssertionError("not truncated")


@pytest.mark.parametrize("make", [
    lambda: gym.make("GreenSpray/ProceduralRoute-v0", split="test"),
    lambda: gym.make("GreenSpray/Procedural-v0", template="route", split="test"),
])
def test_a_large_house_is_truncated_at_its_own_episode_length_not_the_files(make):
    """Test layout 49 is a large house: its route episode lasts 140 s (80.3 m), the file's 60 s."""
    env = make()
    env.reset(seed=0, options={"layout_seed": 49})
    length = env.unwrapped.episode.meta["episode_length_s"]
    assert length == 140.0 and env.unwrapped.episode_steps == 1400
    assert _steps_to_truncation(env) == 1400
    env.reset(seed=0, options={"layout_seed": 0})  # the limit follows each episode
    assert env.unwrapped.episode_steps == round(env.unwrapped.episode.meta["episode_length_s"] * 10)
    assert _steps_to_truncation(env) == env.unwrapped.episode_steps


def test_the_native_vector_env_truncates_at_each_episodes_own_length():
    venv = gym.make_vec("GreenSpray/ProceduralRoute-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        split="test")
    venv.reset(seed=0, options={"layout_seed": 49})
    own = [venv._cores[i].episode_steps for i in range(2)]
    assert own == [1400, 1400] and venv._limits == own
    for k in range(1, 1401):
        _, _, terminated, truncated, _ = venv.step(np.stack([BRAKE, BRAKE]))
        assert not terminated.any() and truncated.all() == (k == 1400), k
    assert venv.step_counts["own_step"] == 0  # the kernels stepped it, and truncated it themselves


def test_train_and_test_draw_from_disjoint_layout_seeds():
    train = gym.make("GreenSpray/ProceduralOncoming-v0", split="train")
    test = gym.make("GreenSpray/ProceduralOncoming-v0", split="test")
    tr, te = set(), set()
    for s in range(4):
        train.reset(seed=s)
        test.reset(seed=s)
        tr.add(train.unwrapped.episode.meta["layout_seed"])
        te.add(test.unwrapped.episode.meta["layout_seed"])
    assert all(SPLITS["train"] <= k < SPLITS["train"] + SPLIT_SIZE for k in tr)
    assert all(SPLITS["test"] <= k < SPLITS["test"] + SPLIT_SIZE for k in te)
    assert SPLITS["train"] + SPLIT_SIZE <= SPLITS["test"]
    assert len(tr) == 4  # reset(seed) picks the layout


def test_reset_seed_picks_layout_and_episode_bit_for_bit_and_layout_seed_fixes_the_layout():
    env = gym.make("GreenSpray/ProceduralForwardBraking-v0", split="train")
    i1, a = _roll(env, 5)
    lay = env.unwrapped.layout
    i2, b = _roll(env, 5)
    assert np.array_equal(a, b) and env.unwrapped.layout == lay
    i3, _ = _roll(env, 6)
    assert env.unwrapped.layout != lay
    _roll(env, 1, {"layout_seed": 3})
    l3 = env.unwrapped.layout
    ep1 = env.unwrapped.episode
    _roll(env, 2, {"layout_seed": 3})
    assert env.unwrapped.layout == l3 and env.unwrapped.episode.meta["layout_index"] == 3
    assert ep1.meta["draws"] != env.unwrapped.episode.meta["draws"]  # same layout, another episode
    assert env.unwrapped.episode.name == "forward-braking@train:3"


def test_an_env_on_a_generated_layout_pickles_and_continues_identically():
    env = gym.make("GreenSpray/ProceduralOncoming-v0", split="test")
    env.reset(seed=2)
    for _ in range(3):
        env.step(np.array([0.3, 0.1], dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    a = [env.step(np.array([0.3, -0.1], dtype=np.float32))[0] for _ in range(5)]
    b = [clone.step(np.array([0.3, -0.1], dtype=np.float32))[0] for _ in range(5)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    clone.reset(seed=7)  # and draws new layouts after unpickling


def test_bad_arguments_are_refused_with_what_is_valid():
    with pytest.raises(ValueError, match="split must be one of train, test"):
        gym.make("GreenSpray/ProceduralOncoming-v0", split="validation")
    with pytest.raises(ValueError, match="template must be one of"):
        gym.make("GreenSpray/Procedural-v0", template="parade")
    with pytest.raises(TypeError, match="needs template="):
        gym.make("GreenSpray/Procedural-v0")
    # a per-template id ran another template when given one (a trial: ProceduralRoute-v0 ran oncoming)
    with pytest.raises(TypeError, match="this id is the 'route' template's; template='oncoming'"):
        gym.make("GreenSpray/ProceduralRoute-v0", template="oncoming")
    with pytest.raises(TypeError, match="this id is the 'route' template's"):
        gym.make_vec("GreenSpray/ProceduralRoute-v0", num_envs=2, template="oncoming")
    assert gym.make("GreenSpray/ProceduralRoute-v0", template="route").unwrapped._episodes.template == "route"
    env = gym.make("GreenSpray/ProceduralOncoming-v0")
    with pytest.raises(ValueError, match="layout index must be a whole number in 0 .. 999999"):
        env.reset(seed=0, options={"layout_seed": -1})
    with pytest.raises(ValueError, match="layout_seed"):
        gym.make("GreenSpray/Oncoming-v0").reset(seed=0, options={"layout_seed": 3})
    with pytest.raises(ValueError, match="expected TEMPLATE@SPLIT:INDEX"):
        parse_placed_name("oncoming@dev:3")
    assert split_seed("test", 4) == SPLITS["test"] + 4


def test_evaluate_layouts_runs_templates_on_test_layouts(tmp_path):
    import evaluate

    names = evaluate.placed_scenarios("oncoming,route", "test:0:2")
    assert names == ["oncoming@test:0", "oncoming@test:1", "route@test:0", "route@test:1"]
    # test layouts 1 and 3 have dead-end aisles, where coverage does not place: once the sweep ran
    # coverage@test:1 on layout 2 (the next placeable one) as well as coverage@test:2, one layout twice
    told = []
    assert evaluate.placed_scenarios("coverage", "test:0:4", told.append) == ["coverage@test:0", "coverage@test:2"]
    assert told == ["coverage: 2 of the 4 layouts test:0:4 (the others cannot host it)"]
    assert [places("coverage", "test", k) for k in range(4)] == [True, False, True, False]
    with pytest.raises(ValueError, match="expected SPLIT:A:B"):
        evaluate.placed_scenarios("all", "test:0")
    with pytest.raises(ValueError, match="runs templates"):
        evaluate.placed_scenarios("my.toml", "test:0:2")
    # an end past the split's last layout is refused at once (it once ran for hours, silent)
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="at most 1000000"):
        evaluate.placed_scenarios("oncoming", "test:0:2000000")
    assert time.perf_counter() - t0 < 1.0
    out = tmp_path / "ev"
    rc = evaluate.main(["--policy", "blind", "--layouts", "test:0:2", "--scenario", "oncoming", "--seeds", "0:1",
                        "--out", str(out), "--workers", "1", "--no-figures", "--quiet"])
    assert rc == 0
    recs = [json.loads(line) for line in (out / "records.jsonl").read_text().splitlines()]
    assert sorted(r["layout_index"] for r in recs) == [0, 1]
    assert all(r["template"] == "oncoming" and r["split"] == "test" and r["layout_seed"] >= SPLITS["test"]
               for r in recs)
    summary = (out / "summary.md").read_text()
    assert "| oncoming | blind | 2 |" in summary  # grouped by template


def test_placeable_generates_each_layout_once_for_all_templates(monkeypatch):
    """The templates' layouts as places() finds them one by one, from one generation per layout."""
    import scenarios.procedural as sp

    calls = []
    real = sp.generate_layout
    monkeypatch.setattr(sp, "generate_layout", lambda seed, spec=None: calls.append(seed) or real(seed, spec))
    fits = sp.placeable(["coverage", "oncoming"], "test", 0, 4)
    assert len(calls) == 4
    monkeypatch.setattr(sp, "generate_layout", real)
    assert fits == {t: [k for k in range(4) if places(t, "test", k)] for t in ("coverage", "oncoming")}
    told = []
    sp.placeable(["route"], "test", 0, 30, progress=lambda d, n: told.append((d, n)))
    assert told == [(25, 30)]
    with pytest.raises(ValueError, match="stop <= 1000000"):
        sp.placeable(["route"], "test", 5, 1_000_001)


def test_a_template_that_places_nowhere_near_the_splits_end_says_so():
    """A trial: layout_seed=999_990 said "layout index must be ... got 1000000" (the skip ahead ran
    off the split's end) where index 5 said the template places on none of the layouts."""
    env = gym.make("GreenSpray/ProceduralCoverage-v0", spec={"dead_end_probability": 1.0})
    with pytest.raises(ValueError, match=r"places on none of train layouts 999996\.\.999999: .*dead-end") as e:
        env.reset(seed=0, options={"layout_seed": SPLIT_SIZE - 4})
    assert "layout index must be" not in str(e.value)
    with pytest.raises(ValueError, match="layout index must be a whole number in 0 .. 999999, got 1000000"):
        env.reset(seed=0, options={"layout_seed": SPLIT_SIZE})
    env.close()


def test_a_procedural_id_draws_and_places_for_the_envs_cart():
    """A trial: cart={"width_m": 1.3, ...} on GreenSpray/ProceduralRoute-v0 drove layouts drawn for
    the default 0.85 m cart: a route through beds, aisles narrower than the cart."""
    import shapely

    from greenspray_env.cart import CartConfig

    cart = {"width_m": 1.0}
    env = gym.make("GreenSpray/ProceduralRoute-v0", cart=cart, spec={"aisle_width_m": [1.15, 1.9]})
    src = env.unwrapped._episodes
    assert src.spec.cart == src.cart == CartConfig(width_m=1.0)
    _, info = env.reset(seed=5)
    lay = info["layout"]
    assert min(a.width_m for a in lay.aisles) >= 1.15
    corridor = shapely.LineString(info["route_xy"]).buffer(0.5 - 1e-6)
    assert not [b.name for kind, b in lay.obstacles() if kind == "bed" and b.polygon().intersects(corridor)]
    env.close()
    # the default cart, given or not: the layouts and placements as ever
    assert gym.make("GreenSpray/ProceduralRoute-v0", cart={}).unwrapped._episodes.spec is None
    with pytest.raises(ValueError, match=r"^no generated layout can hold this cart \(1.3 m wide\): aisle_width_m") as e:
        gym.make("GreenSpray/ProceduralRoute-v0", cart={"width_m": 1.3, "length_m": 1.9, "wheelbase_m": 1.2})
    assert len(str(e.value).splitlines()) == 1
    with pytest.raises(ValueError, match=r"^no generated layout fits this cart .*turning radius 1.71 m") as e:
        gym.make("GreenSpray/ProceduralRoute-v0", cart={"width_m": 1.3, "length_m": 1.9, "wheelbase_m": 1.2},
                 spec={"aisle_width_m": [1.45, 1.9], "max_attempts": 5})
    assert len(str(e.value).splitlines()) == 1


def test_a_longer_cart_drives_generated_houses_with_room_for_it():
    """A trial: cart={"width_m": 1.3, "length_m": 1.9, "wheelbase_m": 1.2} was refused whatever the
    spec (no house drew for it); with the headlands and aisles the refusal names, a procedural env
    resets on a house drawn for it, every aisle reachable, and its route clears the cart's body."""
    import shapely

    from greenspray_env.cart import CartConfig
    from greenspray_env.reachability import check_reachability
    from greenspray_env.route import Route
    from scenarios.loader import route_bodies

    cart = {"width_m": 1.3, "length_m": 1.9, "wheelbase_m": 1.2}
    with pytest.raises(ValueError, match=r"'headland_width_m': \[5.2, 6.7\]") as e:
        gym.make("GreenSpray/ProceduralRoute-v0", cart=cart)
    spec = {"aisle_width_m": [1.45, 1.9], "headland_width_m": [5.2, 6.7]}
    assert "spec={'aisle_width_m': [1.45, 1.9], 'headland_width_m': [5.2, 6.7]}" in str(e.value)
    # (the route template itself still rounds its corners at 1.3 m, tighter than this cart turns: an
    # aisle template here)
    env = gym.make("GreenSpray/Procedural-v0", template="forward-braking", cart=cart, spec=spec)
    cfg = CartConfig(**cart)
    assert env.unwrapped._episodes.spec.cart == cfg
    _, info = env.reset(seed=0)
    lay = info["layout"]
    assert check_reachability(lay, cfg).ok
    bodies = route_bodies(Route(np.asarray(info["route_xy"], float)), cfg)
    obstacles = shapely.union_all([b.polygon() for _, b in lay.obstacles()])
    assert not shapely.intersects(bodies, obstacles).any()
    env.step(env.action_space.sample())
    env.close()
