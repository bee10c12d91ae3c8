"""A saved stable-baselines3 model behind the harness's policy interface (``reset``, ``act``).

``SB3Policy.load("ppo", "baselines/models/ppo_mix_seed0.zip")`` loads the model on the CPU and,
when one lies beside it, the observation normalisation it was trained with:

- ``X.obs_norm.json`` (what ``train.py`` writes beside ``best_model.zip``, ``final_model.zip`` and
  the shipped models: mean, variance, clip and epsilon of the VecNormalize statistics), or
- a VecNormalize pickle: ``X_vecnormalize.pkl``, the checkpoint's ``{algo}_vecnormalize_{n}_steps.pkl``,
  or ``vecnormalize.pkl`` in the same folder.

It acts deterministically (the mean action, clipped to the action space): the same observation
gives the same action, every time.

``X.env.json`` (written beside every model ``train.py`` saves, or else the run's ``config.json``)
records the model's recipe: a model trained on normalised observations whose statistics did not
travel with it is refused at load, naming the missing file (never run un-normalised), and
:meth:`SB3Policy.harness_problems` names the env options of its training (``cart``, ``sensors``,
``sim``) that the harness's evaluation env does not apply.

A model trained with observation blocks or ``action_mode="speed"`` (the issue-16 recipes) carries
those env options in ``X.env.json`` (or its run's ``config.json``); the policy then rebuilds its
observation from the default env's observation and ``info`` and turns its action into the default
env's (:class:`greenspray_env.observation.ObservationAdapter`), so the harness drives it on the
same env as every other policy and it sees and does what it did in training.

:func:`shipped_models` lists the models shipped in ``baselines/models`` (every training seed, from
``baselines/models/shipped.json``) and :func:`shipped_model` the one that ``ppo:shipped`` /
``sac:shipped`` should mean: the best seed by the held-out harness evaluation recorded there.
"""

from __future__ import annotations

import functools
import json
import pickle
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

MODELS_DIR = Path(__file__).resolve().parent / "models"


def _shipped_index() -> dict[str, Any]:
    p = MODELS_DIR / "shipped.json"
    return json.loads(p.read_text()) if p.is_file() else {}


def shipped_models(algo: str) -> list[Path]:
    """Every shipped model of ``algo`` (one per training seed), best first; [] if none."""
    entry = _shipped_index().get(algo)
    if entry:
        return [MODELS_DIR / name for name in entry["models"]]
    return sorted(MODELS_DIR.glob(f"{algo}_mix_seed*.zip"))


def shipped_model(algo: str) -> Path:
    """The shipped model ``{algo}:shipped`` stands for: ``shipped.json``'s best seed (else seed 0)."""
    entry = _shipped_index().get(algo)
    path = MODELS_DIR / (entry["best"] if entry else f"{algo}_mix_seed0.zip")
    if not path.is_file():
        from baselines.training import TRAINABLE_ALGOS

        if algo not in TRAINABLE_ALGOS:  # (td3: SB3Policy loads its models; train.py has no recipe for it)
            raise FileNotFoundError(
                f"no shipped {algo} model, and train.py trains {', '.join(TRAINABLE_ALGOS)} "
                f"only; pass a saved {algo.upper()} model: {algo}:path/to/model.zip"
            )
        raise FileNotFoundError(f"no shipped {algo} model at {path}; train one with train.py --algo {algo} --env mix")
    return path


class ObsNorm:
    """VecNormalize's observation transform: ``clip((obs - mean) / sqrt(var + eps), -clip, clip)``."""

    def __init__(self, mean: np.ndarray, var: np.ndarray, clip_obs: float, epsilon: float) -> None:
        self.mean = np.asarray(mean, dtype=np.float64)
        self.var = np.asarray(var, dtype=np.float64)
        self.clip_obs = float(clip_obs)
        self.epsilon = float(epsilon)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        z = (np.asarray(obs, dtype=np.float64) - self.mean) / np.sqrt(self.var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    @classmethod
    def from_json(cls, path: Path) -> ObsNorm | None:
        d = json.loads(Path(path).read_text())
        if not d.get("norm_obs", True):
            return None
        return cls(np.asarray(d["mean"]), np.asarray(d["var"]), d["clip_obs"], d["epsilon"])

    @classmethod
    def from_vecnormalize_pickle(cls, path: Path) -> ObsNorm | None:
        with open(path, "rb") as f:
            vn = pickle.load(f)  # noqa: S301  (a file train.py wrote; load only your own)
        if not vn.norm_obs:
            return None
        return cls(vn.obs_rms.mean, vn.obs_rms.var, vn.clip_obs, vn.epsilon)


def _env_candidates(model_path: Path) -> list[Path]:
    """Where a model's env options and recipe are read: ``X.env.json``, then files with its
    ``hyperparams``: its card ``X.json`` (a shipped model's, :mod:`baselines.export`), its run's
    ``config.json`` (the run folder, or above its checkpoints/)."""
    p = Path(model_path)
    stem = p.with_suffix("")
    side = stem.with_name(stem.name + ".env.json")
    return [side, stem.with_name(stem.name + ".json"), p.parent / "config.json", p.parent.parent / "config.json"]


#: the key of ``X.env.json`` that holds the rest of the training recipe (see :func:`find_recipe`)
RECIPE_KEY = "trained_with"
#: env options that change what a policy sees or what its actions do, and that the harness's
#: evaluation env (every scenario on the default cart, sensors and simulation) does not take; the
#: adapter rebuilds ``observation`` and ``action_mode``, and the others (``reward``, ``reward_mode``,
#: the mix's ``weights``, ``balance``, ...) shape only the training episodes or their reward
EVAL_FIXED_ENV_KWARGS = ("cart", "sensors", "sim")


def find_policy_env(model_path: Path) -> dict[str, Any]:
    """The env options (``observation``, ``action_mode``) the model was trained with; {} for v0's."""
    side, *configs = _env_candidates(Path(model_path))
    if side.is_file():
        return {k: v for k, v in json.loads(side.read_text()).items() if k != RECIPE_KEY}
    for cfg in configs:
        if cfg.is_file():
            hp = json.loads(cfg.read_text()).get("hyperparams")
            if hp is None:
                continue
            kw = hp.get("env_kwargs") or {}
            return {k: kw[k] for k in ("observation", "action_mode") if k in kw}
    return {}


def find_recipe(model_path: Path) -> tuple[dict[str, Any], Path] | None:
    """What the model's training recorded beyond its observation and action options, and where:
    ``{"norm_obs": bool, "env_kwargs": {...}}`` (every other env option it trained with) from
    ``X.env.json``'s ``trained_with`` (``train.py`` writes it beside every model), else from its run's
    ``config.json``; None where neither says (a model saved before the recipe was recorded)."""
    side, *configs = _env_candidates(Path(model_path))
    if side.is_file():
        recipe = json.loads(side.read_text()).get(RECIPE_KEY)
        if recipe is not None:
            return recipe, side
    for cfg in configs:
        if cfg.is_file():
            hp = json.loads(cfg.read_text()).get("hyperparams")
            if hp is None:
                continue
            from baselines.training import norm_obs_of

            kw = hp.get("env_kwargs") or {}
            recipe = {
                "norm_obs": norm_obs_of(hp.get("normalize")),
                "env_kwargs": {k: v for k, v in kw.items() if k not in ("observation", "action_mode")},
            }
            return recipe, cfg
    return None


def _obs_norm_candidates(model_path: Path) -> list[Path]:
    p = Path(model_path)
    stem = p.with_suffix("")
    candidates = [stem.with_name(stem.name + ".obs_norm.json")]
    m = re.match(r"^(?P<algo>[a-z0-9]+)_(?P<steps>\d+)_steps$", stem.name)
    if m:
        candidates.append(p.with_name(f"{m['algo']}_vecnormalize_{m['steps']}_steps.pkl"))
    return candidates + [stem.with_name(stem.name + "_vecnormalize.pkl"), p.with_name("vecnormalize.pkl")]


def model_files(model_path: str | Path) -> list[str]:
    """The files :meth:`SB3Policy.load` reads for ``model_path``: the model (as named), the
    normalisation and the env options it would use (what must travel with a model to another machine)."""
    p = Path(model_path)
    if not p.is_file() and p.with_suffix(".zip").is_file():
        return model_files(p.with_suffix(".zip"))
    side, card, *configs = _env_candidates(p)
    found = [c for c in (side, card) if c.is_file()] or [next((c for c in configs if c.is_file()), None)]
    sides = [next((c for c in _obs_norm_candidates(p) if c.is_file()), None), *found]
    return [str(model_path)] + [str(c) for c in sides if c is not None]


def find_obs_norm(model_path: Path) -> ObsNorm | None:
    """The normalisation saved beside ``model_path``, or None if the model was trained without one."""
    for c in _obs_norm_candidates(Path(model_path)):
        if c.is_file():
            return ObsNorm.from_json(c) if c.suffix == ".json" else ObsNorm.from_vecnormalize_pickle(c)
    return None


#: the module of a saved model's policy class -> the algorithm that saves it
_POLICY_MODULE_ALGOS = {"stable_baselines3.sac.policies": "sac", "stable_baselines3.td3.policies": "td3"}


def saved_algo(path: str | Path) -> tuple[str | None, str]:
    """The algorithm (``ppo``, ``sac``, ``td3``, ``a2c``; None if not one of SB3's) and the policy
    class name a saved SB3 zip records, read from its ``data`` entry without loading any weights
    (the class is a pickle there: its opcodes are read, never run). ``ValueError`` if it is no SB3 zip."""
    import base64
    import pickletools

    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
        cls = data["policy_class"]
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path} is not a saved stable-baselines3 model (a zip with its 'data'): {e}") from None
    if isinstance(cls, str):  # (not serialised: a name)
        module, name = "", cls
    else:
        module, name = cls.get("__module__", ""), "?"
        try:
            strings: list[str] = []
            for op, arg, _ in pickletools.genops(base64.b64decode(cls.get(":serialized:", ""))):
                if isinstance(arg, str):
                    strings.append(arg)
                if op.name == "STACK_GLOBAL" and len(strings) >= 2:
                    module, name = strings[-2], strings[-1]
                    break
                if op.name == "GLOBAL":
                    module, _, name = arg.partition(" ")
                    break
        except (ValueError, TypeError):  # (binascii.Error is a ValueError)
            pass
    algo = _POLICY_MODULE_ALGOS.get(module)
    if module == "stable_baselines3.common.policies":  # ActorCriticPolicy and kin: PPO's, or A2C's
        algo = "ppo" if "clip_range" in data else "a2c"
    return algo, name


def check_saved_algo(algo: str, path: str | Path) -> None:
    """``ValueError`` in one line if the zip at ``path`` holds another algorithm's model than ``algo``
    (SB3 would load it anyway and fail in torch, e.g. "'ActorCriticPolicy' object has no attribute 'actor'")."""
    found, cls = saved_algo(path)
    if found is not None and found != algo:
        hint = f"use --policy {found}:{path}" if found in ("ppo", "sac", "td3") else "ppo, sac and td3 models load here"
        raise ValueError(f"{path} holds a {found.upper()} model ({cls}), not {algo.upper()}: {hint}")


def _is_default(option: str, value: Any) -> bool:
    """Whether the env option ``cart``, ``sensors`` or ``sim`` ``value`` is the default config
    (``{}``, or every field as its default): nothing the evaluation env lacks."""
    import greenspray_env as gs

    cls = {"cart": gs.CartConfig, "sensors": gs.SensorConfig, "sim": gs.SimConfig}[option]
    try:
        return not value or cls(**value) == cls()
    except (TypeError, ValueError):  # (not a valid mapping of its fields: not the default)
        return False


@functools.cache
def _default_obs_size() -> int:
    """The observation size of the default env (the harness's scenarios all have it)."""
    from greenspray_env.env import GreenhouseEnv

    env = GreenhouseEnv()
    try:
        return int(env.observation_space.shape[0])
    finally:
        env.close()


class SB3Policy:
    """A deterministic policy from a saved SB3 model; ``info`` is not used (the model sees only ``obs``)."""

    def __init__(
        self,
        model: Any,
        obs_norm: ObsNorm | None = None,
        name: str = "sb3",
        env_options: dict | None = None,
        path: Path | None = None,
    ) -> None:
        self.model = model
        self.path = path  # the saved model's file (its recipe lies beside it), if loaded from one
        self.obs_norm = obs_norm
        self.name = name
        self.env_options = dict(env_options or {})
        self.adapter = None
        self.low = model.action_space.low.astype(np.float32)
        self.high = model.action_space.high.astype(np.float32)
        self.last_timing: dict[str, Any] = {}

    @classmethod
    def load(cls, algo: str, path: str | Path) -> SB3Policy:
        from baselines.training import algo_class

        p = Path(path)
        if not p.is_file() and p.with_suffix(".zip").is_file():
            p = p.with_suffix(".zip")
        if not p.is_file():
            raise FileNotFoundError(f"no saved model at {path}")
        check_saved_algo(algo, p)
        import torch

        # one intra-op thread: a small MLP per step gains nothing from more, and on a loaded machine
        # two threads took 79 ms a step against 1.8 ms for one (issue 16; the harness's workers
        # run one policy each)
        torch.set_num_threads(1)
        obs_norm = find_obs_norm(p)
        found = find_recipe(p)
        if obs_norm is None and found is not None and found[0].get("norm_obs"):
            raise FileNotFoundError(
                f"{p} was trained on normalised observations ({found[1].name} says so) but its statistics "
                f"{_obs_norm_candidates(p)[0].name} are not beside it: copy that file with the model"
            )
        model = algo_class(algo).load(p, device="cpu")
        return cls(model, obs_norm, name=f"{algo}:{p}", env_options=find_policy_env(p), path=p)

    def harness_problems(self) -> list[str]:
        """Why the harness's evaluation env (every scenario on the default cart, sensors and simulation)
        cannot drive this model as it was trained, one line each ([] if it can): env options of its
        training that no adapter applies there (:data:`EVAL_FIXED_ENV_KWARGS`), and an observation
        size that differs from what the evaluation env and the model's own options give."""
        problems = []
        found = find_recipe(self.path) if self.path is not None else None
        if found is not None:
            fixed = {k: v for k, v in found[0].get("env_kwargs", {}).items()
                     if k in EVAL_FIXED_ENV_KWARGS and not _is_default(k, v)}
            if fixed:
                opts = ", ".join(f"{k}={json.dumps(v)}" for k, v in fixed.items())
                problems.append(f"trained with env options the evaluation env does not apply ({found[1].name}): {opts}")
        from greenspray_env.observation import observation_config

        n_model = self.model.observation_space.shape[0]
        n_base = _default_obs_size()
        n_blocks = observation_config(self.env_options.get("observation")).size if self.env_options else 0
        if n_model != n_base + n_blocks:
            gives = f"{n_base} + {n_blocks} from its observation options" if n_blocks else f"{n_base}"
            lost = self.path is not None and not any(c.is_file() for c in _env_candidates(self.path))
            hint = f" (no {_env_candidates(self.path)[0].name} beside it: copy it with the model)" if lost else ""
            problems.append(f"the model observes {n_model} values, the evaluation env gives {gives}{hint}")
        return problems

    def reset(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        """The policies are feed-forward; with env options, the adapter starts the episode."""
        if not self.env_options:
            n_model = self.model.observation_space.shape[0]
            if n_model != len(obs):
                raise ValueError(
                    f"{self.name}: the model observes {n_model} values, this env gives {len(obs)}; a model trained "
                    "with observation blocks or another action mode needs its env options beside it "
                    "(NAME.env.json, or the run's config.json): copy them with the model"
                )
            return
        from greenspray_env.observation import ObservationAdapter, observation_config

        self.adapter = ObservationAdapter(
            observation_config(self.env_options.get("observation")),
            self.env_options.get("action_mode", "accel"),
            info["cart_config"],
        )
        self.adapter.reset(info)
        n_model = self.model.observation_space.shape[0]
        n_here = len(obs) + self.adapter.blocks.size
        if n_model != n_here:
            raise ValueError(
                f"{self.name}: the model observes {n_model} values, this env gives {len(obs)} + "
                f"{self.adapter.blocks.size} from its options {self.env_options}; was it trained with other sensors?"
            )

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        if self.adapter is not None:
            x = self.adapter.observe(x, info)
        if self.obs_norm is not None:
            x = self.obs_norm(x)
        action, _ = self.model.predict(x, deterministic=True)
        action = np.clip(np.asarray(action, dtype=np.float32).reshape(-1), self.low, self.high)
        if self.adapter is not None:
            return self.adapter.to_env_action(action, info)
        return action
