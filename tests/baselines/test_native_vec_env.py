"""The SB3 adapter of the native vector env gives what DummyVecEnv gives, step for step."""

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor

from baselines.native_vec_env import EnvIndexVecMonitor, NativeVecEnv
from baselines.training import load_hyperparams, make_vec_env
from baselines.wrappers import MIX_NAME, make_env

RECIPE = load_hyperparams("ppo", MIX_NAME)["env_kwargs"]  # the mix recipe's env options


@pytest.mark.parametrize(
    ("env_id", "kwargs"), [("GreenSpray/LateralCrossing-v0", None), (MIX_NAME, None), (MIX_NAME, RECIPE)]
)
def test_native_vec_env_steps_like_dummy_vec_env(env_id, kwargs):
    n, steps = 3, 260
    dummy = make_vec_env(env_id, n, "dummy", env_kwargs=kwargs)
    native = make_vec_env(env_id, n, "native", env_kwargs=kwargs)
    assert isinstance(native, VecMonitor) and isinstance(native.venv, NativeVecEnv)
    for v in (dummy, native):
        v.seed(123)
    a, b = dummy.reset(), native.reset()
    assert np.array_equal(a, b)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(steps):
        act = rng.uniform(-0.2, 1.0, (n, 2)).astype(np.float32)
        oa, ra, da, ia = dummy.step(act)
        ob, rb, db, ib = native.step(act)
        assert np.array_equal(oa, ob) and np.array_equal(ra, rb) and np.array_equal(da, db)
        for x, y in zip(ia, ib, strict=True):
            assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
            if "terminal_observation" in x:
                ends += 1
                assert np.array_equal(x["terminal_observation"], y["terminal_observation"])
                assert x["episode"]["r"] == y["episode"]["r"] and x["episode"]["l"] == y["episode"]["l"]
                for k in ("is_success", "scenario_id", "stalled"):
                    assert x.get(k) == y.get(k)
    assert ends > 0  # episodes ended and the next ones matched too
    dummy.close()
    native.close()


def test_ppo_learns_on_the_native_vec_env(tmp_path):
    venv = make_vec_env("GreenSpray/LateralCrossing-v0", 4, "native", monitor_dir=tmp_path)
    venv.seed(0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=128, n_epochs=1, device="cpu", seed=0)
    model.learn(512)
    assert model.num_timesteps == 512
    assert (tmp_path / "native.monitor.csv").is_file()
    assert venv.get_attr("spec")[0].id == "GreenSpray/LateralCrossing-v0"
    assert venv.env_method("get_wrapper_attr", "spec", indices=[1])[0].id == "GreenSpray/LateralCrossing-v0"
    venv.close()


def _dummy(env_id, n, **kw):
    from stable_baselines3.common.vec_env import DummyVecEnv

    return DummyVecEnv([lambda: make_env(env_id, **kw)] * n)


def _same_info(a, b):
    """Two info values equal (numpy arrays by value, dicts and lists item by item)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and set(a) == set(b) and all(_same_info(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_same_info(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return a == b


def test_per_env_reset_options_are_dummy_vec_envs():
    """Per-env options (SB3 documents a list) were refused at reset ("same options"), and the refusal
    stuck: every later reset raised until set_options(None)."""
    env_id, n = "GreenSpray/LateralCrossing-v0", 3
    native, dummy = NativeVecEnv(lambda: make_env(env_id), n), _dummy(env_id, n)
    for v in (native, dummy):
        v.seed(7)
        v.set_options([{"scenario_seed": 1}, {"scenario_seed": 2}, {"scenario_seed": 2}])
    assert np.array_equal(native.reset(), dummy.reset())
    for v in (native, dummy):
        v.set_options([None, {"scenario_seed": 4}, None])
    assert np.array_equal(native.reset(), dummy.reset())
    assert np.array_equal(native.reset(), dummy.reset())  # (options are used once)
    with pytest.raises(ValueError, match="2 options for 3 envs"):
        native.set_options([{"scenario_seed": 1}] * 2)
    native.reset()  # the refusal does not stick
    with pytest.raises(ValueError, match="reset_mask"):
        native.set_options({"reset_mask": [1, 0, 1]})


def test_set_attr_and_env_method_reach_the_kernels():
    """NativeVecEnv.set_attr / env_method wrote to the sub-envs and never told the vector env: its
    kernels kept the old cart and sensor configs (GreenhouseVectorEnv.set_attr / call refresh them)."""
    from greenspray_env import CartConfig, SensorConfig
    from greenspray_env.vector import GreenhouseVectorEnv

    def fn():
        return make_env("GreenSpray/LeaderAgv-v0")

    native = NativeVecEnv(fn, 2)
    ref = GreenhouseVectorEnv(2, env_fn=fn, autoreset_mode="same_step")
    control = GreenhouseVectorEnv(2, env_fn=fn, autoreset_mode="same_step")  # no change: the change shows
    native.seed(3)
    assert np.array_equal(native.reset(), ref.reset(seed=3)[0])
    control.reset(seed=3)
    a = np.tile(np.array([0.9, 0.05], np.float32), (2, 1))

    def steps(k):
        differs = False
        for _ in range(k):
            ob, rb, _, _ = native.step(a)
            oa, ra, _, _, _ = ref.step(a)
            oc, _, _, _, _ = control.step(a)
            assert np.array_equal(oa, ob) and np.array_equal(ra.astype(np.float32), rb)
            differs |= not np.array_equal(ob, oc)
        return differs

    steps(3)
    cart = CartConfig(max_accel_mps2=0.05, max_speed_mps=1.2)
    native.set_attr("cart_config", cart)
    ref.set_attr("cart_config", cart)
    assert steps(8)
    sensors = SensorConfig(max_range_m=4)
    native.env_method("set_wrapper_attr", "sensor_config", sensors)
    ref.call("set_wrapper_attr", "sensor_config", sensors)
    control.set_attr("cart_config", cart)
    assert steps(5)
    assert native.venv.step_counts["own_step"] == 0


def test_a_refused_set_attr_is_kept_by_no_sub_env_and_the_steps_run_on_as_an_untouched_twin():
    """NativeVecEnv.set_attr set the value on every sub-env, then the kernels' refresh refused it on the
    first (cart_config.length_m mid-episode): every sub-env kept the value it refused, or took one its
    neighbour refused, and the next step raised. Now all or none, as GreenhouseVectorEnv.set_attr."""
    from greenspray_env import CartConfig

    env_id = "GreenSpray/LeaderAgv-v0"
    fns = [lambda: make_env(env_id, cart={"length_m": 1.6}), lambda: make_env(env_id)]  # 0 refuses, 1 would not
    native, twin = NativeVecEnv(fns), NativeVecEnv(fns)
    for v in (native, twin):
        v.seed(3)
        v.reset()
    a = np.array([[0.6, 0.05], [0.4, -0.05]], np.float32)
    for _ in range(3):
        native.step(a), twin.step(a)
    before = native.get_attr("cart_config")
    for value, indices in ((CartConfig(max_speed_mps=1.2), None), (CartConfig(max_speed_mps=1.2), [1, 0])):
        with pytest.raises(ValueError, match=r"cart_config\.length_m changed mid-episode"):
            native.set_attr("cart_config", value, indices)
    assert all(c is b for c, b in zip(native.get_attr("cart_config"), before, strict=True))
    assert [c._ep_configs for c in native.venv._cores] == [c._ep_configs for c in twin.venv._cores]
    native.set_attr("cart_config", CartConfig(max_speed_mps=1.2), [1])  # what sub-env 1 alone takes, it takes
    twin.set_attr("cart_config", CartConfig(max_speed_mps=1.2), 1)
    for _ in range(30):
        o, r, d, _ = native.step(a)
        ot, rt, dt, _ = twin.step(a)
        assert np.array_equal(o, ot) and np.array_equal(r, rt) and np.array_equal(d, dt)


def test_reset_infos_are_each_envs_as_dummy_vec_envs():
    """reset_infos was always [{}]; DummyVecEnv gives each env's reset info (and the next episode's
    at an autoreset)."""
    env_id, n = "GreenSpray/LateralCrossing-v0", 2
    native, dummy = NativeVecEnv(lambda: make_env(env_id), n), _dummy(env_id, n)
    for v in (native, dummy):
        v.seed(5)
        v.reset()
    assert all(native.reset_infos[i] for i in range(n))
    assert _same_info(native.reset_infos, dummy.reset_infos)
    a = np.tile(np.array([1.0, 0.3], np.float32), (n, 1))
    ended = 0
    for _ in range(400):
        _, _, da, _ = dummy.step(a)
        _, _, db, _ = native.step(a)
        assert np.array_equal(da, db)
        ended += int(da.sum())
        assert _same_info(native.reset_infos, dummy.reset_infos)
        if ended >= 2:
            break
    assert ended >= 2


def test_full_info_level_gives_the_last_steps_whole_info():
    env_id, n = "GreenSpray/LateralCrossing-v0", 2
    native, dummy = NativeVecEnv(lambda: make_env(env_id), n, info_level="full"), _dummy(env_id, n)
    for v in (native, dummy):
        v.seed(5)
        v.reset()
    a = np.tile(np.array([1.0, 0.3], np.float32), (n, 1))
    for _ in range(400):
        _, _, da, ia = dummy.step(a)
        _, _, db, ib = native.step(a)
        if da.any():
            break
    i = int(np.flatnonzero(da)[0])
    assert db[i]
    for k in ("cart", "route", "safety", "time_s", "reward_terms", "is_success"):
        assert _same_info(ia[i][k], ib[i][k]), k


def test_closed_native_vec_env_refuses_to_step():
    venv = NativeVecEnv(lambda: make_env("GreenSpray/LateralCrossing-v0"), 2)
    venv.reset()
    venv.close()
    with pytest.raises(RuntimeError, match="is closed"):
        venv.reset()
    with pytest.raises(RuntimeError, match="is closed"):
        venv.step(np.zeros((2, 2), np.float32))


def test_monitor_file_names_the_env_as_dummy_vec_envs_monitor(tmp_path):
    """The native monitor file's header said "env_id": "None" (VecMonitor read the VecEnv's spec)."""
    import json

    for env_id in ("GreenSpray/LateralCrossing-v0", MIX_NAME):
        d = tmp_path / env_id.replace("/", "_")
        for kind in ("dummy", "native"):
            make_vec_env(env_id, 2, kind, monitor_dir=d).close()
        header = [json.loads((d / f).read_text().splitlines()[0][1:]) for f in ("0.monitor.csv", "native.monitor.csv")]
        assert header[1]["env_id"] == header[0]["env_id"]
        if env_id != MIX_NAME:
            assert header[1]["env_id"] == env_id


def test_sb3_make_vec_env_with_vec_env_cls_native_is_dummy_vec_envs():
    """``make_vec_env(ID, vec_env_cls=NativeVecEnv)`` failed: TypeError, missing n_envs (SB3 passes a
    list of env factories)."""
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    env_id, n = "GreenSpray/LateralCrossing-v0", 2
    kw = {"max_episode_steps": 40}
    native = sb3_make_vec_env(env_id, n, seed=2, vec_env_cls=NativeVecEnv, env_kwargs=kw)
    dummy = sb3_make_vec_env(env_id, n, seed=2, vec_env_cls=DummyVecEnv, env_kwargs=kw)
    assert isinstance(native, NativeVecEnv) and native.num_envs == n
    assert np.array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(1)
    episodes = 0
    for _ in range(90):
        act = rng.uniform(-0.2, 1.0, (n, 2)).astype(np.float32)
        oa, ra, da, ia = dummy.step(act)
        ob, rb, db, ib = native.step(act)
        assert np.array_equal(oa, ob) and np.array_equal(ra, rb) and np.array_equal(da, db)
        for x, y in zip(ia, ib, strict=True):
            if "episode" in x:
                episodes += 1
                assert x["episode"]["r"] == y["episode"]["r"] and x["episode"]["l"] == y["episode"]["l"]
    assert episodes >= 2
    with pytest.raises(ValueError, match="2 env factories and n_envs=3"):
        NativeVecEnv([lambda: make_env(env_id)] * 2, 3)


def test_an_env_it_cannot_step_is_refused_at_construction():
    # NativeVecEnv(lambda: gym.make("CartPole-v1"), 2) was accepted and failed at its first step
    # ("actions must have shape (2, 2)")
    import gymnasium as gym

    with pytest.raises(ValueError, match=r"env_fn made CartPole-v1 with action space Discrete\(2\): use .*DummyVecEnv"):
        NativeVecEnv(lambda: gym.make("CartPole-v1"), 2)


def _info_diffs(a, b, path=""):
    """Where two infos differ (keys or values; numpy arrays and scalars by value)."""
    if isinstance(a, dict) or isinstance(b, dict):
        if not (isinstance(a, dict) and isinstance(b, dict)):
            return [f"{path}: {a!r:.60} vs {b!r:.60}"]
        out = [f"{path}: keys only dummy's {sorted(set(a) - set(b))}, only native's {sorted(set(b) - set(a))}"] \
            if set(a) != set(b) else []  # fmt: skip
        for k in set(a) & set(b):
            out += _info_diffs(a[k], b[k], f"{path}.{k}")
        return out
    if isinstance(a, list | tuple) and isinstance(b, list | tuple) and len(a) == len(b):
        return [d for j, (x, y) in enumerate(zip(a, b, strict=True)) for d in _info_diffs(x, y, f"{path}[{j}]")]
    same = np.array_equal(np.asarray(a), np.asarray(b)) if isinstance(a, np.ndarray) else a == b
    same = same and isinstance(a, bool) == isinstance(b, bool)  # (a flag where the env gives a dict, a number)
    return [] if same else [f"{path}: {a!r:.60} vs {b!r:.60}"]


@pytest.mark.parametrize(
    ("env_id", "kwargs", "level"),
    [("GreenSpray/Oncoming-v0", {}, "minimal"), ("GreenSpray/Oncoming-v0", {}, "full"),
     (MIX_NAME, RECIPE, "minimal"), (MIX_NAME, RECIPE, "full")],  # fmt: skip
)
def test_infos_are_dummy_vec_envs_at_each_info_level(env_id, kwargs, level):
    """Every step's infos, key for key and value for value, as DummyVecEnv(Monitor(env)) at the same
    info_level: a step that ended no episode carried only ``TimeLimit.truncated`` (no ``cost``), and an
    ended one's ``contact`` was a bool with the dict in ``contact_detail``, even at ``"full"``. At
    ``"minimal"`` the adapter leaves out ``reward_terms`` (the kernels build them for the full info only)."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    n, steps = 3, 300
    kw = {**kwargs, "info_level": level}
    keys = ("is_success", "scenario_id") if env_id == MIX_NAME else ("is_success",)
    dummy = DummyVecEnv([lambda: Monitor(make_env(env_id, **kw), info_keywords=keys) for _ in range(n)])
    native = EnvIndexVecMonitor(NativeVecEnv(lambda: make_env(env_id, **kw), n, info_level=level), info_keywords=keys)
    for v in (dummy, native):
        v.seed(4)
    assert np.array_equal(dummy.reset(), native.reset())
    rng = np.random.default_rng(0)
    ends = contacts = 0
    for t in range(steps):
        act = rng.uniform(-1.0, 1.0, (n, 2)).astype(np.float32)
        oa, _, da, ia = dummy.step(act)
        ob, _, db, ib = native.step(act)
        assert np.array_equal(oa, ob) and np.array_equal(da, db)
        for j, (x, y) in enumerate(zip(ia, ib, strict=True)):
            x = dict(x)
            if level == "minimal":
                assert "reward_terms" not in y
                x.pop("reward_terms")
            for e in (x, y):
                e.get("episode", {}).pop("t", None)  # (the wall time)
            assert not _info_diffs(x, y), (t, j, _info_diffs(x, y)[:5])
            ends += bool(da[j])
            contacts += bool(da[j] and x["contact"])
    assert ends >= 3 and contacts >= 1  # episodes ended (some in a contact) and the next ones matched too
    dummy.close()
    native.close()
