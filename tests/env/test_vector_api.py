"""The native vector env's API beyond the trajectories (tests/env/test_vector.py): its info, its
argument checks and mid-episode changes, each as a third new user's trial found it broken."""

import gymnasium as gym
import numpy as np
import pytest

import greenspray_env  # noqa: F401  (registers the ids)
from greenspray_env import RewardConfig
from greenspray_env.vector import GreenhouseVectorEnv

RECIPE = {  # the PPO mix recipe's reward (baselines/hyperparams/ppo.yaml)
    "action_mode": "speed",
    "observation": {"blocks": ["lookahead", "objects", "prev_action", "cruise"]},
    "reward_mode": "criteria",
}


def test_full_info_reward_terms_of_the_criteria_reward_are_the_single_envs():
    """``info_level="full"`` gave the shaped reward's term names, all 0.0, under the criteria reward."""
    venv = gym.make_vec("GreenSpray/OperatorFollowing-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        info_level="full", **RECIPE)
    env = gym.make("GreenSpray/OperatorFollowing-v0", **RECIPE)
    venv.reset(seed=3)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    nonzero = 0
    for _ in range(25):
        a = rng.uniform(0, 1, (2, 2)).astype(np.float32)
        _, r, _, _, vinfo = venv.step(a)
        _, r0, _, _, info = env.step(a[0])
        assert {k for k in vinfo["reward_terms"] if not k.startswith("_")} == set(info["reward_terms"])
        for k, v in info["reward_terms"].items():
            assert vinfo["reward_terms"][k][0] == v, k
        assert r[0] == r0
        nonzero += any(v != 0.0 for v in info["reward_terms"].values())
    assert nonzero > 20


def test_set_attr_of_a_config_mid_episode_reaches_the_kernels():
    """``set_attr("reward_config", ...)`` mid-episode was ignored until a reset (the kernels kept their
    constants), and after the reset every sub-env fell to its own slow step()."""
    new = RewardConfig(progress_per_m=100.0, time=5.0)
    venv = GreenhouseVectorEnv(2)
    env = greenspray_env.GreenhouseEnv()
    venv.reset(seed=1)
    env.reset(seed=1)
    a = np.tile(np.array([0.8, 0.0], np.float32), (2, 1))
    for _ in range(5):
        venv.step(a)
        env.step(a[0])
    venv.set_attr("reward_config", new)
    env.reward_config = new
    for _ in range(5):
        _, r, _, _, _ = venv.step(a)
        _, r0, _, _, _ = env.step(a[0])
        assert r[0] == r0 and abs(r0) > 1.0
    venv.reset(seed=2)
    venv.step(a)
    assert venv.step_counts["own_step"] == 0
    with pytest.raises(ValueError, match="3 values for 2 sub-envs"):
        venv.set_attr("reward_config", [new, new, new])


def test_full_info_takes_a_contact_in_any_sub_env():
    """A contact in sub-env 1 while sub-env 0 had none crashed Gymnasium's info batching (a dict
    after None); in the other order the detail came back garbled."""
    for order in ((0, 1), (1, 0)):
        venv = gym.make_vec("GreenSpray/Oncoming-v0", num_envs=2, vectorization_mode="vector_entry_point",
                            info_level="full")
        venv.reset(seed=0)
        a = np.zeros((2, 2), np.float32)
        a[order[0]] = (-1.0, 0.0)  # stands
        a[order[1]] = (1.0, 0.0)  # drives into the oncoming AGV
        seen = False
        for _ in range(80):
            _, _, te, _, info = venv.step(a)
            detail = info["contact_detail"]
            assert detail.dtype == object and detail[order[0]] is None
            if detail[order[1]] is not None:
                assert detail[order[1]]["kind"] in ("agv", "person", "bed", "pillar", "wall", "clutter")
                assert info["contact"][order[1]] and not info["contact"][order[0]]
                seen = True
                break
        assert seen, order


def test_full_info_of_procedural_layouts_with_routes_of_other_lengths():
    """``info_level="full"`` on a procedural id failed at reset: each layout's route has its own length."""
    venv = gym.make_vec("GreenSpray/ProceduralRoute-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        info_level="full")
    _, info = venv.reset(seed=0)
    arrays = {k: v for k, v in info.items() if isinstance(v, np.ndarray) and v.dtype == object
              and any(isinstance(x, np.ndarray) for x in v)}
    assert arrays, sorted(info)  # the per-layout arrays came back, one per sub-env
    for i in range(2):
        _, single = gym.make("GreenSpray/ProceduralRoute-v0").reset(seed=i)
        for k, v in arrays.items():
            assert np.array_equal(v[i], single[k]), k
    assert any(arrays[k][0].shape != arrays[k][1].shape for k in arrays)


def test_contact_flag_stays_true_for_the_episode_as_the_single_envs():
    """With contacts not ending the episode, the single env's ``info["contact"]`` stays the first
    contact; the vector env's flag was True at that step only."""
    kw = {"sim": {"terminate_on_contact": False}}
    venv = gym.make_vec("GreenSpray/Oncoming-v0", num_envs=2, vectorization_mode="vector_entry_point", **kw)
    env = gym.make("GreenSpray/Oncoming-v0", **kw)
    venv.reset(seed=0)
    env.reset(seed=0)
    a = np.tile(np.array([1.0, 0.0], np.float32), (2, 1))
    flags = []
    for _ in range(60):
        _, _, _, _, vinfo = venv.step(a)
        _, _, _, _, info = env.step(a[0])
        assert bool(vinfo["contact"][0]) == bool(info["contact"])
        flags.append(bool(vinfo["contact"][0]))
    assert flags[-1] and not flags[0]  # a contact happened, and it stays


def test_actions_of_other_than_real_numbers_are_refused_as_the_single_env_does():
    venv = GreenhouseVectorEnv(3)
    venv.reset(seed=0)
    for bad in (np.zeros((3, 2), dtype=bool), np.zeros((3, 2), dtype=complex), np.full((3, 2), "a")):
        with pytest.raises(ValueError, match="real numbers"):
            venv.step(bad)
    venv.step(np.zeros((3, 2), dtype=np.int64))  # integers are real numbers (the single env takes them)


def test_reset_and_set_attr_arguments_get_clear_errors():
    venv = GreenhouseVectorEnv(3)
    with pytest.raises(TypeError, match="an int or a list of 3"):
        venv.reset(seed=1.5)
    with pytest.raises(TypeError, match="an int or a list of 3"):
        venv.reset(seed="x")
    with pytest.raises(TypeError, match="each sub-env's seed"):
        venv.reset(seed=[1, 2.5, 3])
    with pytest.raises(ValueError, match="2 seeds for 3"):
        venv.reset(seed=[1, 2])
    with pytest.raises(TypeError, match="must be a dict"):
        venv.reset(options=[1])
    with pytest.raises(ValueError, match="booleans"):
        venv.reset(options={"reset_mask": np.array([0, 1, 2])})
    venv.reset(seed=[1, None, 3], options={"reset_mask": np.array([1, 0, 1])})


def test_human_rendering_is_refused_for_every_id():
    for env_id in ("GreenSpray/Greenhouse-v0", "GreenSpray/Oncoming-v0", "GreenSpray/ProceduralRoute-v0"):
        with pytest.raises(ValueError, match="rgb_array"):
            gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", render_mode="human")


def test_same_step_autoreset_with_full_info_gives_the_last_steps_whole_info():
    """Same-step autoreset put only is_success, cost and contact in ``final_info`` and dropped the
    reset info; with full info the last step's whole info is there and the reset info in ``info``,
    as Gymnasium's same-step autoreset gives them."""
    venv = GreenhouseVectorEnv(2, max_episode_steps=6, autoreset_mode="same_step", info_level="full")
    env = gym.wrappers.TimeLimit(greenspray_env.GreenhouseEnv(), 6)
    venv.reset(seed=5)
    env.reset(seed=5)
    a = np.tile(np.array([0.6, 0.1], np.float32), (2, 1))
    for _ in range(6):
        _, _, _, tr, info = venv.step(a)
        _, _, _, tr0, last = env.step(a[0])
    assert tr.all() and tr0
    final = venv.final_infos[0]  # the per-env dict (what info["final_info"] batches)
    assert final["cart"] == last["cart"] and final["route"] == last["route"] and final["time_s"] == last["time_s"]
    assert final["is_success"] == last["is_success"] and final["contact"] is False
    batched = info["final_info"]  # Gymnasium's layout: a dict of batched arrays
    assert batched["cart"]["x_m"][0] == last["cart"]["x_m"] and batched["time_s"][0] == last["time_s"]
    assert batched["_cart"].all() and not batched["contact"].any() and batched["contact"].dtype == bool
    _, first = env.reset()
    assert info["_route_xy"][0] and np.array_equal(info["route_xy"][0], first["route_xy"])
    assert info["episode_name"][0] == first["episode_name"]


def test_rendered_frames_are_the_single_envs():
    """The frames' lidar rays were drawn from the float32 observation (2e-7 m off): 231 pixels differed."""
    venv = gym.make_vec("GreenSpray/LateralCrossing-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        render_mode="rgb_array")
    env = gym.make("GreenSpray/LateralCrossing-v0", render_mode="rgb_array")
    venv.reset(seed=0)
    env.reset(seed=0)
    a = np.tile(np.array([0.7, 0.05], np.float32), (2, 1))
    for _ in range(10):
        venv.step(a)
        env.step(a[0])
    frames = venv.render()
    assert np.array_equal(frames[0], env.render())


def test_same_step_final_info_is_sync_vector_envs_layout():
    """``info["final_info"]`` was an object array of dicts: Gymnasium's idiom
    ``info["final_info"]["is_success"][info["_final_info"]]`` raised IndexError. SyncVectorEnv gives a
    dict of batched arrays (each with its mask) and an object array of final observations."""
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    n, limit = 3, 5
    venv = GreenhouseVectorEnv(n, max_episode_steps=limit, autoreset_mode="same_step")
    sync = SyncVectorEnv([lambda: gym.wrappers.TimeLimit(greenspray_env.GreenhouseEnv(), limit)] * n,
                         autoreset_mode=AutoresetMode.SAME_STEP)
    venv.reset(seed=0)
    sync.reset(seed=0)
    a = np.tile(np.array([0.5, 0.0], np.float32), (n, 1))
    for _ in range(limit):
        ob, _, _, _, info = venv.step(a)
        oa, _, _, _, want = sync.step(a)
    assert np.array_equal(ob, oa)
    assert isinstance(info["final_info"], dict) and info["_final_info"].all()
    mask = info["_final_info"]
    assert np.array_equal(info["final_info"]["is_success"][mask], want["final_info"]["is_success"][want["_final_info"]])
    assert np.array_equal(info["final_info"]["cost"], want["final_info"]["cost"])
    assert np.array_equal(info["final_info"]["_is_success"], want["final_info"]["_is_success"])
    assert info["final_obs"].dtype == object and all(
        np.array_equal(x, y) for x, y in zip(info["final_obs"], want["final_obs"], strict=True))
    assert [d["is_success"] for d in venv.final_infos] == list(want["final_info"]["is_success"])


def test_a_closed_vector_env_refuses_to_step_or_reset():
    venv = GreenhouseVectorEnv(2)
    venv.reset(seed=0)
    venv.close()
    with pytest.raises(RuntimeError, match="is closed"):
        venv.step(np.zeros((2, 2)))
    with pytest.raises(RuntimeError, match="is closed"):
        venv.reset(seed=0)


def test_next_step_autoreset_ignores_the_action_of_a_sub_env_it_resets():
    """A NaN action for a sub-env being autoreset (its action ignored) was refused."""
    venv = GreenhouseVectorEnv(2, max_episode_steps=3)
    venv.reset(seed=0)
    a = np.zeros((2, 2))
    for _ in range(3):
        _, _, _, tr, _ = venv.step(a)
    assert tr.all()
    venv.step(np.full((2, 2), np.nan))  # both reset this step: the actions are ignored
    with pytest.raises(ValueError, match="action of sub-env 1 contains NaN"):
        venv.step(np.array([[0.0, 0.0], [np.nan, 0.0]]))


def test_bad_actions_seeds_and_reset_options_name_what_and_where():
    venv = GreenhouseVectorEnv(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 2\)"):
        venv.step([[0.0, 0.0], [0.0]])  # ragged (numpy: "setting an array element with a sequence")
    with pytest.raises(ValueError, match="seed of sub-env 1 is -2"):
        venv.reset(seed=[1, -2])
    with pytest.raises(ValueError, match="seed of sub-env 0 is -1"):
        venv.reset(seed=-1)
    with pytest.raises(ValueError, match=r"reset of sub-env 1 \(seed 4\) failed: reset option route_start must be"):
        venv.reset(seed=[3, 4], options={"route_start": 1.5, "reset_mask": [False, True]})
