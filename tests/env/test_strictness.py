"""The env's API is strict and its resets leave nothing behind (issue 15, item 3): every id pickles and
deep-copies, a finished episode must be reset, actions are shape (2,) real numbers, reset options
are checked by name, and a reset leaves no reference cycles for the garbage collector."""

import copy
import gc
import pickle
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import greenspray_env  # noqa: F401  (registers the ids)
import scenarios

IDS = sorted(i for i in gym.registry if i.startswith("GreenSpray/") and i != "GreenSpray/Scenario-v0")
USER_FILE = Path(scenarios.loader.__file__).parent / "data" / "oncoming.toml"


def _make(env_id):
    if env_id == "GreenSpray/Scenario-v0":
        return gym.make(env_id, scenario=str(USER_FILE))
    if env_id == "GreenSpray/Procedural-v0":  # the one id that needs a template
        return gym.make(env_id, template="oncoming", split="test")
    return gym.make(env_id)


def _steps(env, n=15):
    rng = np.random.default_rng(4)
    out = []
    for _ in range(n):
        obs, r, term, trunc, _ = env.step(rng.uniform(-0.2, 1.0, 2).astype(np.float32))
        out.append(np.r_[obs, r])
        if term or trunc:
            break
    return np.concatenate(out)


@pytest.mark.parametrize("env_id", [*IDS, "GreenSpray/Scenario-v0"])
@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_every_id_pickles_and_deep_copies_mid_episode(env_id, how):
    env = _make(env_id)
    env.reset(seed=5)
    _steps(env, 3)
    twin = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    assert np.array_equal(_steps(env), _steps(twin))  # the copy goes on exactly as the original
    fresh = pickle.loads(pickle.dumps(_make(env_id))) if how == "pickle" else copy.deepcopy(_make(env_id))
    fresh.reset(seed=5)  # and one copied before its first reset works too
    fresh2 = _make(env_id)
    fresh2.reset(seed=5)
    assert np.array_equal(_steps(fresh), _steps(fresh2))


def _drive_into_a_bed(env):
    env.reset(seed=0)
    for _ in range(300):
        _, _, term, trunc, info = env.step(np.array([1.0, 1.0], np.float32))  # full left lock: into bed 0
        if term:
            return info
    raise AssertionError("the cart never reached the bed")


def test_step_after_termination_needs_a_reset():
    env = gym.make("GreenSpray/Greenhouse-v0").unwrapped
    info = _drive_into_a_bed(env)
    assert info["contact"]  # (a dict: {} before any contact)
    with pytest.raises(RuntimeError, match=r"episode has ended .*contact.*call reset\(\)"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=1)
    env.step(np.zeros(2, np.float32))  # a reset starts it again


def test_step_before_reset_is_refused():
    with pytest.raises(RuntimeError, match="reset"):
        gym.make("GreenSpray/Greenhouse-v0").unwrapped.step(np.zeros(2, np.float32))


@pytest.mark.parametrize(
    "action",
    [
        np.zeros((1, 2), np.float32),
        np.zeros(3),
        np.float32(0.5),
        [[0.1, 0.2]],
        ["0.1", "0.2"],
        "ab",
        [True, False],
        np.array([True, False]),
        np.array([0.1 + 1j, 0.2]),
        [1 + 2j, 0.0],
        [0.1, None],
        np.array(["a", "b"]),
        [[0.1], [0.2, 0.3]],
        [np.nan, 0.0],
        np.array([0.1, np.inf], np.float32),
    ],
    ids=repr,
)
def test_a_bad_action_is_refused_saying_what_is_wrong(action):
    env = gym.make("GreenSpray/Greenhouse-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action (must|contains)"):
        env.step(action)


@pytest.mark.parametrize(
    "action",
    [[0.1, 0.2], (0.1, -0.2), np.array([0.1, 0.2]), np.array([1, 0]), [np.float32(0.1), np.int64(0)], [1, -1]],
    ids=repr,
)
def test_real_actions_of_shape_2_are_taken(action):
    env = gym.make("GreenSpray/Greenhouse-v0").unwrapped
    env.reset(seed=0)
    ref = gym.make("GreenSpray/Greenhouse-v0").unwrapped
    ref.reset(seed=0)
    obs = env.step(action)[0]
    assert np.array_equal(obs, ref.step(np.asarray(action, dtype=np.float32))[0])


@pytest.mark.parametrize(
    ("options", "error", "named"),
    [
        ("x", TypeError, "reset options must be a dict"),
        ([("scenario_seed", 1)], TypeError, "reset options must be a dict"),
        ({"scenario_seed": -1}, ValueError, "scenario_seed"),
        ({"scenario_seed": 1.5}, ValueError, "scenario_seed"),
        ({"scenario_seed": True}, ValueError, "scenario_seed"),
        ({"scenario_seed": "3"}, ValueError, "scenario_seed"),
        ({"scenario_sed": 3}, ValueError, "scenario_sed"),
    ],
)
def test_bad_reset_options_are_refused_by_name(options, error, named):
    env = gym.make("GreenSpray/Oncoming-v0").unwrapped
    with pytest.raises(error, match=named):
        env.reset(seed=0, options=options)


def test_good_reset_options_are_taken():
    env = gym.make("GreenSpray/Oncoming-v0").unwrapped
    a = env.reset(seed=0, options={"scenario_seed": 3})[0]
    b = env.reset(seed=9, options={"scenario_seed": np.int64(3)})[0]
    assert np.array_equal(a, b)
    env.reset(seed=0, options={})
    env.reset(seed=0, options=None)


@pytest.mark.parametrize("env_id", ["GreenSpray/Greenhouse-v0", "GreenSpray/LeaderAgv-v0", "GreenSpray/Coverage-v0"])
def test_a_reset_leaves_no_reference_cycles(env_id):
    env = gym.make(env_id).unwrapped
    for seed in range(3):  # warm: lazy imports and caches are not the env's per-reset garbage
        env.reset(seed=seed)
        _steps(env, 5)
    gc.collect()
    gc.disable()
    gc.set_debug(gc.DEBUG_SAVEALL)
    try:
        for seed in range(3, 8):
            env.reset(seed=seed)
            _steps(env, 20)
        env.reset(seed=8)
        found = gc.collect()
        kinds = sorted({type(o).__name__ for o in gc.garbage})
    finally:
        gc.set_debug(0)
        gc.garbage.clear()
        gc.enable()
    assert found == 0, f"{found} objects in reference cycles after 6 resets: {kinds}"


def _rss_mb() -> float:
    import resource

    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


@pytest.mark.slow
def test_rss_stays_flat_over_200k_steps_and_2000_resets_without_forcing_the_gc():
    env = gym.make("GreenSpray/LeaderAgv-v0", sim={"terminate_on_contact": False}).unwrapped
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (4096, 2)).astype(np.float32)
    for i in range(200):  # warm-up: allocator pools, compiled kernels, lazily built caches
        if i % 10 == 0:
            env.reset(seed=i)
        env.step(actions[i])
    collected = []

    def count(phase, info):
        if phase == "stop":
            collected.append(info["collected"])

    gc.collect()  # what the set-up left; from here on the collector is left alone
    gc.callbacks.append(count)
    try:
        before = _rss_mb()
        for i in range(200_000):
            if i % 100 == 0:
                env.reset(seed=i)
            env.step(actions[i % 4096])
        after = _rss_mb()
    finally:
        gc.callbacks.remove(count)
    assert sum(collected) == 0, f"the automatic GC found {sum(collected)} objects in cycles"
    assert after - before < 5.0, f"RSS {before:.1f} -> {after:.1f} MB over 200k steps and 2,000 resets"
