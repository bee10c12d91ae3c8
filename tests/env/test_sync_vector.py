"""Gymnasium's own vector envs over ``gym.make`` of the ids (CleanRL-style code builds
``SyncVectorEnv([make_env] * n)``): they batch every step's info, contacts included, and give the
native vector env's trajectories. A trial found ``SyncVectorEnv`` crashing at the first contact
(``info["contact"]`` was None before a contact and a dict after, which Gymnasium cannot batch)."""

import gymnasium as gym
import numpy as np
import pytest

import greenspray_env  # noqa: F401  (registers the ids)

N = 3


@pytest.mark.parametrize("env_id", ["GreenSpray/LateralCrossing-v0", "GreenSpray/Oncoming-v0"])
@pytest.mark.parametrize("info_level", ["full", "minimal"])
def test_sync_vector_env_batches_contacts_and_steps_as_the_native_env(env_id, info_level):
    sync = gym.vector.SyncVectorEnv([lambda: gym.make(env_id, info_level=info_level)] * N)
    native = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point")
    a0, _ = sync.reset(seed=7)
    b0, _ = native.reset(seed=7)
    assert np.array_equal(a0, b0)
    rng = np.random.default_rng(1)
    contacts = 0
    for _ in range(200):
        act = rng.uniform(-0.2, 1.0, (N, 2)).astype(np.float32)
        oa, ra, ta, tra, ia = sync.step(act)
        ob, rb, tb, trb, ib = native.step(act)
        assert np.array_equal(oa, ob) and np.array_equal(ra, rb)
        assert np.array_equal(ta, tb) and np.array_equal(tra, trb)
        hit = ia["_contact"] & ia["contact"].get("_kind", np.zeros(N, dtype=bool))  # ({} batches to {})
        assert np.array_equal(hit, ib["contact"] & ib["_contact"])  # the native flag: the episode's contact
        if hit.any():
            i = int(np.flatnonzero(hit)[0])
            assert isinstance(ia["contact"]["kind"][i], str) and ia["contact"]["name"][i]
            assert ia["contact"]["time_s"][i] > 0.0
        contacts += int(hit.sum())
    assert contacts > 0  # the run had contacts, and batching them did not crash
    sync.close()
    native.close()


def test_the_single_envs_contact_is_an_empty_dict_until_a_contact():
    env = gym.make("GreenSpray/LateralCrossing-v0")
    _, info = env.reset(seed=0)
    assert info["contact"] == {}
    for _ in range(400):
        _, _, term, trunc, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if info["contact"]:
            assert set(info["contact"]) == {"kind", "name", "time_s"}
            break
        assert info["contact"] == {}
        if term or trunc:
            break
    env.close()


@pytest.mark.parametrize("env_id", ["GreenSpray/Greenhouse-v0", "GreenSpray/ProceduralOncoming-v0"])
def test_the_reset_info_has_the_step_infos_keys(env_id):
    """A trial's code read ``info["is_success"]`` right after reset: a KeyError."""
    env = gym.make(env_id)
    _, info0 = env.reset(seed=0)
    _, _, _, _, info1 = env.step(np.zeros(2, np.float32))
    assert set(info1) <= set(info0)
    assert info0["is_success"] is False and info0["reward_terms"] == {} and info0["contact"] == {}
    env.close()
