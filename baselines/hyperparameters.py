"""Hyperparameter files and ``--set`` overrides (``train.py --hyperparams``, ``--set``): loading an
entry, merging the overrides into it, and the checks of what SB3 would only refuse once the run's
folder exists (the policy, its ``policy_kwargs``, the model SB3 builds from them).

* :func:`load_hyperparams`: a file (or a folder: its ``{algo}.yaml``) keyed by env id; a file that
  is not YAML, not a table, or whose entry is not a table is refused in one line.
* :func:`merge_overrides`: ``--set KEY=VALUE`` on a key whose value is a table merges into it, key by
  key and table by table (``--set 'env_kwargs={"reward": {"harsh_accel": 0.005}}'`` keeps the
  recipe's other ``env_kwargs`` and reward weights); a ``null`` removes its key; any other value
  (a number, a list, a table where the recipe has none) replaces.
* :func:`model_problems`: one line per problem of ``policy`` and ``policy_kwargs`` (a policy of the
  algorithm that takes these observations; options the policy class takes; ``activation_fn`` a
  ``torch.nn`` class; ``net_arch`` layer sizes), then the model built once, on stand-in envs of the
  run's spaces (no env stepped, a replay buffer capped), for anything else SB3 refuses.
"""

from __future__ import annotations

import difflib
import inspect
import warnings
from pathlib import Path
from typing import Any

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
_REMOVED = "(unset)"


def load_hyperparams(algo: str, env_id: str, path: str | Path | None = None) -> dict[str, Any]:
    """The entry for ``env_id`` (or ``default``) of ``{algo}.yaml`` (``path``: a file, or a folder
    holding ``{algo}.yaml``; default ``baselines/hyperparams``), as a plain dict."""
    import yaml

    p = Path(path) if path else HYPERPARAMS_DIR
    if p.is_dir():
        p = p / f"{algo}.yaml"
    if not p.is_file():
        raise FileNotFoundError(f"no hyperparameter file {p}; add one keyed by env id (see ppo.yaml)")
    try:
        table = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        what = " ".join(str(getattr(e, "problem", None) or e).split())
        raise ValueError(f"{p}: not valid YAML ({what}{where})") from None
    table = {} if table is None else table
    if not isinstance(table, dict):
        raise ValueError(f"{p}: must be a table keyed by env id (or 'default'), got a {type(table).__name__}")
    key = env_id if env_id in table else "default"
    if key not in table:
        raise KeyError(f"{p} has no entry for {env_id!r} and no 'default'; keys: {sorted(table)}")
    if not isinstance(table[key], dict):
        raise ValueError(f"{p}[{key}]: must be a table of hyperparameters, got {type(table[key]).__name__} "
                         f"{table[key]!r:.60}")  # fmt: skip
    hp = dict(table[key])
    for k in ("n_timesteps", "n_envs"):
        if k not in hp:
            raise KeyError(f"{p}[{key}] lacks {k!r}")
    return hp


def merge_overrides(base: dict[str, Any], extra: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """``base`` with ``extra`` merged in (``--set``: a table into a table, recursively; ``None``
    removes the key; anything else replaces), and what changed, one ``key.sub: old -> new`` each."""
    changes: list[str] = []

    def merge(into: dict[str, Any], over: dict[str, Any], path: str) -> dict[str, Any]:
        out = dict(into)
        for k, v in over.items():
            name = f"{path}{k}"
            if v is None:
                if k in out:
                    changes.append(f"{name}: {_short(out.pop(k))} -> {_REMOVED}")
            elif isinstance(v, dict) and isinstance(out.get(k), dict):
                out[k] = merge(out[k], v, f"{name}.")
            elif k not in out or out[k] != v:
                changes.append(f"{name}: {_short(out[k]) if k in out else _REMOVED} -> {_short(v)}")
                out[k] = v
        return out

    return merge(dict(base), dict(extra), ""), changes


def override_note(changes: list[str]) -> str:
    """The one line saying what ``--set`` changed of the hyperparameter file's entry."""
    return f"--set overrides the hyperparameter file's {'; '.join(changes)} (the rest of its entry kept)"


def _short(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 40 else s[:37] + "..."


def policy_kwargs(pk: dict[str, Any] | None) -> dict[str, Any]:
    """``policy_kwargs`` as SB3 takes them: ``activation_fn`` named by its ``torch.nn`` class."""
    import torch.nn

    pk = dict(pk or {})
    if isinstance(pk.get("activation_fn"), str):
        pk["activation_fn"] = getattr(torch.nn, pk["activation_fn"])
    return pk


def _activation_problem(v: Any) -> str | None:
    import torch.nn

    if not isinstance(v, str):
        return f"policy_kwargs.activation_fn: must name a torch.nn activation class (e.g. Tanh, ReLU), got {v!r:.60}"
    cls = getattr(torch.nn, v, None)
    if isinstance(cls, type) and issubclass(cls, torch.nn.Module):
        return None
    names = [n for n in dir(torch.nn) if isinstance(getattr(torch.nn, n), type) and n[:1].isupper()]
    close = [n for n in names if n.lower() == v.lower()] or difflib.get_close_matches(v, names, 1)
    hint = f"did you mean {close[0]}?" if close else "e.g. Tanh, ReLU, ELU"
    return f"policy_kwargs.activation_fn: torch.nn has no activation class {v!r} ({hint})"


def _net_arch_problem(v: Any, heads: tuple[str, ...]) -> str | None:
    def sizes(x: Any) -> bool:
        return isinstance(x, list) and all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in x)

    if sizes(v) or (isinstance(v, dict) and v and set(v) <= set(heads) and all(sizes(x) for x in v.values())):
        return None
    return (f"policy_kwargs.net_arch: a list of layer sizes (whole numbers >= 1) or a table "
            f"{{{': [...], '.join(heads)}: [...]}}, got {v!r:.60}")  # fmt: skip


def model_problems(algo_cls, hp: dict[str, Any], n_envs: int, observation_space, action_space) -> list[str]:
    """One line per problem of ``hp``'s ``policy`` and ``policy_kwargs`` for ``algo_cls`` on envs of
    these spaces; where there is none, the model is built once (on ``n_envs`` stand-in envs of the
    spaces, nothing stepped) and what SB3 refuses is the line. Call after the type checks of
    :func:`baselines.sessions.input_problems` passed."""
    import gymnasium as gym
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
    from stable_baselines3.common.preprocessing import is_image_space

    policy = hp.get("policy", "MlpPolicy")
    aliases = dict(getattr(algo_cls, "policy_aliases", {}))
    name = algo_cls.__name__
    if not isinstance(policy, str):
        return []  # (input_problems says so)
    if policy not in aliases:
        return [f"policy: {policy!r} is not a {name} policy (valid: {', '.join(sorted(aliases))})"]
    if policy == "CnnPolicy" and not is_image_space(observation_space):
        return [f"policy: CnnPolicy takes image observations and the env's are a vector {observation_space.shape}: "
                "use MlpPolicy"]  # fmt: skip
    if policy == "MultiInputPolicy" and not isinstance(observation_space, gym.spaces.Dict):
        return [f"policy: MultiInputPolicy takes dict observations and the env's are a vector "
                f"{observation_space.shape}: use MlpPolicy"]  # fmt: skip
    pk = hp.get("policy_kwargs")
    if pk is not None and not isinstance(pk, dict):
        return [f"policy_kwargs: must be a table of policy options, got {type(pk).__name__} {pk!r:.60}"]
    problems = []
    pcls = aliases[policy]
    params = inspect.signature(pcls.__init__).parameters
    takes = [k for k in params if k not in ("self", "observation_space", "action_space", "lr_schedule")]
    if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        for k in pk or {}:
            if k not in takes:
                problems.append(f"policy_kwargs.{k}: unknown option of {name}'s {policy} ({pcls.__name__}) "
                                f"(valid: {', '.join(sorted(k for k in takes if k != 'kwargs'))})")  # fmt: skip
    if pk and "activation_fn" in pk:
        problems.append(_activation_problem(pk["activation_fn"]))
    if pk and "net_arch" in pk:
        heads = ("pi", "vf") if issubclass(algo_cls, OnPolicyAlgorithm) else ("pi", "qf")
        problems.append(_net_arch_problem(pk["net_arch"], heads))
    problems = [p for p in problems if p]
    return problems or _build_problems(algo_cls, hp, n_envs, observation_space, action_space)


def _build_problems(algo_cls, hp: dict[str, Any], n_envs: int, observation_space, action_space) -> list[str]:
    """The model built once on stand-in envs: ``[]``, or the one line of what SB3 (or torch) refused."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    class Stand(gym.Env):  # the spaces only: SB3 builds a model from them and never steps it here
        def __init__(self) -> None:
            self.observation_space, self.action_space = observation_space, action_space

    meta = ("n_timesteps", "n_envs", "policy", "normalize", "env_kwargs")
    kwargs = {k: v for k, v in hp.items() if k not in meta}
    kwargs["policy_kwargs"] = policy_kwargs(kwargs.get("policy_kwargs"))
    if isinstance(kwargs.get("buffer_size"), int):  # (the check needs no room for the run's transitions)
        kwargs["buffer_size"] = min(kwargs["buffer_size"], max(1, n_envs) * 2)
    try:
        with warnings.catch_warnings():  # (the real model's warnings come when the run builds it)
            warnings.simplefilter("ignore")
            venv = DummyVecEnv([Stand for _ in range(max(1, n_envs))])
            algo_cls(hp.get("policy", "MlpPolicy"), venv, device="cpu", verbose=0, **kwargs)
    except Exception as e:  # noqa: BLE001 (whatever SB3 or torch raise: said in one line, before any folder)
        msg = " ".join(str(e).split())
        msg = msg if len(msg) <= 200 else msg[:197] + "..."
        return [f"hyperparameters: {algo_cls.__name__} cannot be built with them: {type(e).__name__}: {msg}"]
    return []
