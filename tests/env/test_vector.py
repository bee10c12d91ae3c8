"""The native vector env: every sub-env is the single env with the same seed, bit for bit."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import greenspray_env  # noqa: F401  (registers the ids)
from greenspray_env import ActorEvent, ActorSpec
from greenspray_env.vector import GreenhouseVectorEnv

NEEDS_ARGS = ("GreenSpray/Scenario-v0", "GreenSpray/Procedural-v0")  # a file / a template (their ids are here)
IDS = sorted(i for i in gym.registry if i.startswith("GreenSpray/") and i not in NEEDS_ARGS)
CROWD = (
    ActorSpec("person", ((12.0, 0.3), (12.0, 1.3), (12.5, 1.3), (12.5, 0.3)), 0.8, name="crosser"),
    ActorSpec("person", ((1.0, 2.0), (1.0, 12.0)), 1.0, name="headland walker"),
    ActorSpec("agv", ((27.0, 0.8), (5.0, 0.8)), 0.6, events=(ActorEvent(8.0, "stop"), ActorEvent(10.0, "go"))),
)


def _actions(n_steps, n_envs, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1, 1, (n_steps, n_envs, 2)).astype(np.float32)
    a[:, :, 0] = np.abs(a[:, :, 0]) * 0.9 + 0.1 * a[:, :, 0]  # mostly forward, so carts reach things
    return a


def single_trajectory(make, seed, actions):
    """What one single env does under ``actions`` (T, 2) with NEXT_STEP autoreset, as rows."""
    env = make()
    obs, _ = env.reset(seed=seed)
    rows = [("reset", obs.tobytes())]
    ended = False
    for a in actions:
        if ended:
            obs, _ = env.reset()
            rows.append(("reset", obs.tobytes()))
            ended = False
            continue
        obs, r, te, tr, info = env.step(a)
        rows.append((obs.tobytes(), float(r), bool(te), bool(tr), bool(info["is_success"]), float(info["cost"])))
        ended = te or tr
    return rows


def vector_trajectories(venv, seed, actions):
    obs, _ = venv.reset(seed=seed)
    n = venv.num_envs
    rows = [[("reset", obs[i].tobytes())] for i in range(n)]
    ended = np.zeros(n, dtype=bool)
    for a in actions:
        obs, r, te, tr, info = venv.step(a)
        for i in range(n):
            if ended[i]:
                rows[i].append(("reset", obs[i].tobytes()))
            else:
                rows[i].append(
                    (obs[i].tobytes(), float(r[i]), bool(te[i]), bool(tr[i]), bool(info["is_success"][i]),
                     float(info["cost"][i]))
                )
        ended = te | tr
    return rows


def assert_same(single, vec, label):
    assert len(single) == len(vec)
    for t, (x, y) in enumerate(zip(single, vec, strict=True)):
        assert x == y, f"{label}: first difference at step {t}"


@pytest.mark.parametrize("env_id", IDS)
def test_every_sub_env_is_the_single_env_bit_for_bit(env_id):
    n, steps, seed = 2, 160, 11
    actions = _actions(steps, n)
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, GreenhouseVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    vec = vector_trajectories(venv, seed, actions)
    for i in range(n):
        single = single_trajectory(lambda: gym.make(env_id), seed + i, actions[:, i])
        assert_same(single, vec[i], f"{env_id} sub-env {i}")


TRAINING_OPTIONS = {  # the PPO mix recipe's env options (baselines/hyperparams/ppo.yaml)
    "action_mode": "speed",
    "observation": {"blocks": ["lookahead", "objects", "prev_action", "cruise"]},
    "reward_mode": "criteria",
    "reward": {"stall_truncate_s": 3.0},
    "info_level": "minimal",
}


@pytest.mark.parametrize("env_id", ["GreenSpray/Oncoming-v0", "GreenSpray/Route-v0"])
def test_bit_for_bit_with_the_training_options(env_id):
    """Speed actions, observation blocks, the criteria reward and its stall truncation: the vector
    env calls the env's own modules for them, so the numbers stay the single env's."""
    n, steps, seed = 2, 160, 21
    actions = _actions(steps, n, seed=2)
    actions[5:60, :, 0] = -1.0  # stand still for a while: on the route the stall clock runs out
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **TRAINING_OPTIONS)
    vec = vector_trajectories(venv, seed, actions)
    assert venv.unwrapped.step_counts["own_step"] == 0
    if env_id == "GreenSpray/Route-v0":
        assert any(r[3] for r in vec[0] if r[0] != "reset")  # truncated by the stall clock
    for i in range(n):
        single = single_trajectory(lambda: gym.make(env_id, **TRAINING_OPTIONS), seed + i, actions[:, i])
        assert_same(single, vec[i], f"{env_id} sub-env {i}")


def test_the_kernels_write_the_blocks_with_more_objects_than_slots_and_block_orders():
    """The crowd (three actors, two slots for objects), the blocks in another order and fewer
    lookahead distances: the kernels write every block (no sub-env falls back to the env's own
    fill), and the numbers stay the single env's."""
    kw = dict(TRAINING_OPTIONS, actors=CROWD, sim={"terminate_on_contact": False},
              observation={"blocks": ["cruise", "objects", "lookahead", "prev_action"], "n_objects": 2,
                           "lookahead_m": [0.3, 2.0, 40.0]})
    n, steps, seed = 3, 260, 5
    actions = _actions(steps, n, seed=7)
    venv = GreenhouseVectorEnv(n, max_episode_steps=200, **kw)
    vec = vector_trajectories(venv, seed, actions)
    assert venv.step_counts["own_step"] == 0 and venv._batched.all() and venv._crit.all()
    for i in range(n):
        single = single_trajectory(
            lambda: gym.wrappers.TimeLimit(greenspray_env.GreenhouseEnv(**kw), 200), seed + i, actions[:, i]
        )
        assert_same(single, vec[i], f"sub-env {i}")


def test_np_interp1_is_numpys_interp():
    from greenspray_env.vector_kernels import np_interp1

    rng = np.random.default_rng(0)
    for _ in range(200):
        n = int(rng.integers(2, 40))
        xp = np.cumsum(rng.uniform(1e-3, 2.0, n)) - rng.uniform(0, 5)
        fp = rng.normal(0, 10, n)
        x = np.concatenate([rng.uniform(xp[0] - 1, xp[-1] + 1, 30), xp, [xp[0], xp[-1]]])
        lo = 3
        pad_xp, pad_fp = np.r_[np.zeros(lo), xp, np.zeros(2)], np.r_[np.ones(lo), fp, np.ones(2)]
        got = np.array([np_interp1(v, pad_xp, pad_fp, lo, lo + n) for v in x])
        assert got.tobytes() == np.interp(x, xp, fp).tobytes()


def test_blocks_kernels_are_observation_blocks_fill():
    """``vector_kernels.lookahead_batch`` and ``blocks_batch`` against ``ObservationBlocks.fill`` on
    random routes, poses and perception lists (ties in distance, more objects than slots, the cart
    past the route's end, headings across +-pi)."""
    from greenspray_env import vector_kernels as K
    from greenspray_env.observation import ObservationBlocks, ObservationConfig

    rng = np.random.default_rng(1)
    for trial in range(120):
        order = list(rng.permutation(["lookahead", "objects", "prev_action", "cruise"])[: rng.integers(1, 5)])
        cfg = ObservationConfig(blocks=tuple(order), n_objects=int(rng.integers(1, 5)),
                                lookahead_m=tuple(np.sort(rng.choice(np.linspace(0.1, 30, 300), 4, replace=False))))
        blocks = ObservationBlocks(cfg, 1.5)
        route = np.cumsum(rng.normal(0, 1, (int(rng.integers(2, 30)), 2)), axis=0)
        blocks.reset(route, float(rng.uniform(0, 2)))
        x, y = rng.normal(0, 5, 2)
        h = float(rng.uniform(-np.pi, np.pi))
        v = float(rng.uniform(-0.5, 1.5))
        s = float(rng.uniform(0, blocks._rs[-1] + 5.0))
        prev = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)))
        perception = []
        for k in range(int(rng.integers(0, 7))):
            ox, oy = (x + 2.0, y) if k < 2 else (x + rng.normal(0, 6), y + rng.normal(0, 6))  # two tie
            kind = str(rng.choice(["person", "agv"]))
            perception.append({"x_m": float(ox), "y_m": float(oy), "vx_mps": float(rng.normal()),
                               "vy_mps": float(rng.normal()), "length_m": float(rng.uniform(0.2, 6)),
                               "width_m": float(rng.uniform(0.2, 6)), "kind": kind})
        want = np.zeros(blocks.size, dtype=np.float32)
        cart = {"x_m": float(x), "y_m": float(y), "heading_rad": h, "speed_mps": v}
        blocks.fill(want, cart, s, perception, prev)

        rows = sorted(((math.hypot(o["x_m"] - x, o["y_m"] - y), o) for o in perception), key=lambda r: r[0])
        objects = np.zeros((1, cfg.n_objects, 8))
        for i, (_, o) in enumerate(rows[: cfg.n_objects]):
            objects[0, i] = (o["x_m"] - x, o["y_m"] - y, o["vx_mps"], o["vy_mps"], o["length_m"], o["width_m"],
                             o["kind"] == "person", o["kind"] == "agv")
        pose = np.array([[x, y, h]])
        n_r = len(blocks._rs)
        look, head = K.lookahead_batch(pose, np.array([s]), np.asarray(cfg.lookahead_m), blocks._rs, blocks._rx,
                                       blocks._ry, blocks._rh, np.array([0]), np.array([n_r]), cfg.lookahead_scale_m)
        obs = np.full((2, 3 + blocks.size), 7.0, dtype=np.float32)
        K.blocks_batch(obs, np.array([1]), 3, np.array([K.BLOCK_CODES[b] for b in order]), pose, np.array([v]), look,
                       np.sin(head), np.cos(head), objects, np.array([min(len(rows), cfg.n_objects)]),
                       np.array([prev]), np.array([min(max(blocks._cruise / 1.5, 0.0), 1.0)]), cfg.n_objects,
                       cfg.object_scale_m, cfg.object_speed_scale_mps, cfg.object_size_scale_m)
        assert obs[1, 3:].tobytes() == want.tobytes(), f"trial {trial}: {order}"
        assert (obs[0] == 7.0).all() and (obs[1, :3] == 7.0).all()  # nothing else written


def test_bit_for_bit_through_contacts_and_long_episodes_with_actors():
    """Contacts not ending the episode, three moving actors: the skip of pymunk is exercised both
    ways (free space and near things), and the pose stays pymunk's."""
    kw = {"actors": CROWD, "sim": {"terminate_on_contact": False}}
    n, steps, seed = 4, 400, 3
    actions = _actions(steps, n, seed=5)
    venv = GreenhouseVectorEnv(n, max_episode_steps=300, **kw)
    vec = vector_trajectories(venv, seed, actions)
    for i in range(n):
        single = single_trajectory(
            lambda: gym.wrappers.TimeLimit(greenspray_env.GreenhouseEnv(**kw), 300), seed + i, actions[:, i]
        )
        assert_same(single, vec[i], f"sub-env {i}")
    assert any(r[0] == "reset" for r in vec[0][1:])  # an episode ended and the next one ran too


def test_lidar_noise_draws_from_each_sub_envs_generator():
    kw = {"sensors": {"range_noise_std_m": 0.05}, "actors": CROWD[:1]}
    actions = _actions(60, 2)
    vec = vector_trajectories(GreenhouseVectorEnv(2, **kw), 8, actions)
    for i in range(2):
        single = single_trajectory(lambda: greenspray_env.GreenhouseEnv(**kw), 8 + i, actions[:, i])
        assert_same(single, vec[i], "noise")


def test_same_step_autoreset_gives_final_obs():
    venv = gym.make_vec(
        "GreenSpray/Greenhouse-v0", num_envs=2, vectorization_mode="vector_entry_point",
        max_episode_steps=5, autoreset_mode="same_step",
    )
    venv.reset(seed=0)
    for _ in range(4):
        _, _, te, tr, info = venv.step(np.zeros((2, 2), np.float32))
        assert not (te | tr).any() and "final_obs" not in info
    obs, _, te, tr, info = venv.step(np.zeros((2, 2), np.float32))
    assert tr.all() and info["_final_obs"].all()
    first, _ = gym.make("GreenSpray/Greenhouse-v0").reset(seed=0)
    assert not np.array_equal(info["final_obs"][0], obs[0])  # obs is the next episode's first


def test_full_info_matches_the_single_env():
    kw = {"actors": CROWD}
    venv = GreenhouseVectorEnv(2, info_level="full", **kw)
    env = greenspray_env.GreenhouseEnv(**kw)
    venv.reset(seed=4)
    env.reset(seed=4)
    for a in _actions(30, 2):
        _, _, _, _, vinfo = venv.step(a)
        _, _, _, _, info = env.step(a[0])
    for group in ("cart", "route", "safety", "reward_terms"):
        for k, v in info[group].items():
            assert vinfo[group][k][0] == v, (group, k)
    assert vinfo["time_s"][0] == info["time_s"]
    assert [p["track_id"] for p in vinfo["perception"][0]] == [p["track_id"] for p in info["perception"]]


def test_bad_actions_and_arguments_are_refused():
    venv = GreenhouseVectorEnv(2)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 2)))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 2\)"):
        venv.step(np.zeros(2))
    with pytest.raises(ValueError, match="sub-env 1"):
        venv.step(np.array([[0.0, 0.0], [np.nan, 0.0]]))
    with pytest.raises(ValueError, match="autoreset_mode"):
        GreenhouseVectorEnv(2, autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="info_level"):
        GreenhouseVectorEnv(2, info_level="all")
    with pytest.raises(ValueError, match="num_envs"):
        GreenhouseVectorEnv(0)


def test_rewards_add_their_terms_in_order_on_every_python():
    """The env adds a step's reward terms one after the other (``env.sum_terms``), as the kernels
    do: Python 3.12's ``sum`` of floats compensates, and with it the native vector env's rewards
    differed from the single env's (found on 3.12: the bit-for-bit tests failed there)."""
    from greenspray_env.env import sum_terms

    terms = {"a": 1e16, "b": 1.0, "c": -1e16}
    assert sum_terms(terms) == 0.0  # (1e16 + 1) rounds to 1e16; a compensated sum gives 1.0
    assert sum_terms({"progress": -0.0}) == 0.0 and math.copysign(1.0, sum_terms({"progress": -0.0})) == 1.0


def test_lidar_360_is_scene_cast_bit_for_bit_on_random_scenes():
    """The native env's 360-degree lidar tests each edge only against the beams in the angle it spans
    (the bearings of its ends, shared along a box's edges): every range is still ``scene_cast``'s, on
    scenes of rotated boxes, walls, people and AGVs, with the mount on an edge, on a corner, on an
    edge's line, inside a box, and edges across the beams' seam behind the cart."""
    from greenspray_env.actors import actor_table
    from greenspray_env.geometry import polygon_segments, rect_corners, scene_cast
    from greenspray_env.sensors import SensorConfig
    from greenspray_env.vector_kernels import lidar_360

    rng = np.random.default_rng(7)
    angles = SensorConfig().beam_angles()
    assert len(angles) >= 32 and SensorConfig().fov_deg >= 360.0
    people = [ActorSpec("person", route=((1.0, 1.0), (2.0, 1.0)), speed_mps=1.0)] * 2
    agvs = [ActorSpec("agv", route=((1.0, 1.0), (2.0, 1.0)), speed_mps=1.0)] * 2
    from greenspray_env.actors import make_actors

    for trial in range(600):
        segs = []
        for _ in range(int(rng.integers(1, 12))):
            c = rect_corners(*rng.uniform(-6, 6, 2), rng.uniform(-4, 4), *rng.uniform(0.05, 3, 3))
            segs.append(polygon_segments(np.asarray(c)))
        segs.append(rng.uniform(-8, 8, (int(rng.integers(0, 5)), 4)))  # loose walls
        segs = np.ascontiguousarray(np.vstack(segs))
        ox, oy = rng.uniform(-3, 3, 2)
        kind = trial % 5
        if kind == 1:  # the mount on an edge
            x0, y0, x1, y1 = segs[int(rng.integers(len(segs)))]
            t = rng.uniform()
            ox, oy = x0 + t * (x1 - x0), y0 + t * (y1 - y0)
        elif kind == 2:  # on a corner
            ox, oy = segs[int(rng.integers(len(segs))), :2]
        elif kind == 3:  # on an edge's line, beyond it
            x0, y0, x1, y1 = segs[int(rng.integers(len(segs)))]
            t = rng.uniform(1.5, 3)
            ox, oy = x0 + t * (x1 - x0), y0 + t * (y1 - y0)
        actors = make_actors(people[: int(rng.integers(0, 3))] + agvs[: int(rng.integers(0, 3))])
        for a in actors:
            a.x, a.y, a.heading = *rng.uniform(-5, 5, 2), rng.uniform(-4, 4)
        table = actor_table(actors) if actors else np.zeros((0, 9))
        heading = float(rng.choice([0.0, math.pi, -math.pi / 2, rng.uniform(-7, 7)]))
        max_range = float(rng.choice([3.0, 12.0]))
        want = scene_cast(ox, oy, angles + heading, max_range, segs, table)
        got = lidar_360(ox, oy, heading, angles, max_range, segs, table)
        assert np.array_equal(got, want), (trial, np.flatnonzero(got != want))


def test_perceived_batch_is_the_envs_perception_or_says_it_is_unsure():
    """The objects block's rows by the kernel (libm's hypot) are ``_perceived_rows``' (Python's
    ``math.hypot``) wherever the kernel is sure; it is unsure exactly where the two could differ: an
    actor at the perception reach, two perceived at one distance (then Python decides)."""
    from greenspray_env.actors import actor_table
    from greenspray_env.env import GreenhouseEnv
    from greenspray_env.vector import _perceived_rows
    from greenspray_env.vector_kernels import perceived_batch

    env = GreenhouseEnv(actors=CROWD)
    env.reset(seed=0)
    reach = env.sensor_config.perception_range_m
    mount_x = env.sensor_config.mount_x_m
    rng = np.random.default_rng(5)
    unsure_seen = sure_seen = 0
    for trial in range(800):
        c = env._cart
        c.x, c.y, c.heading = *rng.uniform(2, 20, 2), float(rng.uniform(-7, 7))
        ox, oy = env._lidar.mount(c.x, c.y, c.heading)
        for k, a in enumerate(env._actors):
            r = float(rng.uniform(0, reach + 3))
            ang = float(rng.choice([0.0, 0.5 * math.pi, rng.uniform(-4, 4)]))
            a.x, a.y = ox + r * math.cos(ang), oy + r * math.sin(ang)
            a.vx, a.vy = rng.uniform(-1, 1, 2)
            if trial % 4 == 1 and k == 0:  # exactly at the reach, along an axis (hypot exact)
                a.x, a.y = ox + reach + a.spec.bounding_radius_m, oy
            if trial % 4 == 2 and k == 1:  # at the same distance from the cart as actor 0
                b = env._actors[0]
                a.x, a.y = c.x - (b.x - c.x), c.y - (b.y - c.y)
        table = actor_table(env._actors)
        bound = np.array([a.spec.bounding_radius_m for a in env._actors])
        n_obj = 2
        objects, n_seen, unsure = perceived_batch(
            np.zeros(1, dtype=np.int64), np.array([[c.x, c.y]]), np.array([c.heading]), mount_x, table,
            np.array([0, len(env._actors)]), bound, reach, n_obj)
        rows = _perceived_rows(env, c.x, c.y)
        if unsure[0]:
            unsure_seen += 1
            continue
        sure_seen += 1
        want = np.zeros((n_obj, 8))
        for i, r in enumerate(rows[:n_obj]):
            want[i] = r[1:]
        assert n_seen[0] == min(len(rows), n_obj)
        assert np.array_equal(objects[0], want), trial
    assert unsure_seen >= 300 and sure_seen >= 300  # both the constructed edge cases and the plain ones ran
