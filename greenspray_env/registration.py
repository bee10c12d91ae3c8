"""Gymnasium ids, registered on ``import greenspray_env``.

The scenario ids come from the files: every ``*.toml`` in the ``scenarios`` package's ``data/``
folder (the folder ``scenarios.available()`` lists) is registered as ``GreenSpray/<CamelName>-v0``
(``lateral-crossing.toml`` -> ``GreenSpray/LateralCrossing-v0``), so a file dropped into that
folder is an id with no other edit. The ids have no ``max_episode_steps``: the entry point wraps
the env in :class:`~greenspray_env.env.EpisodeTimeLimit`, which truncates each episode at its own
``episode_length_s`` at the env's control rate (a generated layout's episode is longer on a larger
house; ``sim={"control_hz": 25}`` keeps the seconds). The steps :data:`SCENARIO_IDS` lists are the
file's length at the default 10 Hz, for reference. The folder is found without importing
``scenarios`` (the env never imports it), and each file is read for that one number only; the
scenario itself is loaded, and checked, when the id is made, through the lazy entry point
``scenarios.env_factory:make_env``.
:func:`register_scenario_dir` registers the files of another folder the same way (an id already
registered for another file is an error naming both, never the other file under the folder's name).
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import gymnasium as gym

#: Control steps (10 Hz) before truncation for the default task (100 s).
GREENHOUSE_MAX_STEPS = 1000
SCENARIO_ENTRY_POINT = "scenarios.env_factory:make_env"
#: ``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``: the native vector env
VECTOR_ENTRY_POINT = "greenspray_env.vector:make_vec"
SCENARIO_VECTOR_ENTRY_POINT = "scenarios.env_factory:make_vec_env"
#: ids that are not a scenario file's
RESERVED_IDS = ("GreenSpray/Greenhouse-v0", "GreenSpray/Scenario-v0", "GreenSpray/Procedural-v0")
PROCEDURAL_ENTRY_POINT = "scenarios.env_factory:make_procedural_env"
PROCEDURAL_VECTOR_ENTRY_POINT = "scenarios.env_factory:make_procedural_vec_env"
#: the bundled scenarios that are templates on generated layouts (scenarios.templates.TEMPLATES)
PROCEDURAL_TEMPLATES = ("lateral-crossing", "forward-braking", "codirectional", "oncoming", "operator-following",
                        "leader-agv", "route", "coverage")


def scenario_id(name: str) -> str:
    """The gym id of a scenario file's name: ``leader-agv`` -> ``GreenSpray/LeaderAgv-v0``."""
    camel = "".join(p[:1].upper() + p[1:] for p in re.split(r"[^0-9A-Za-z]+", name) if p)
    if not camel:
        raise ValueError(f"a scenario file name needs a letter or digit to make an id from, got {name!r}")
    return f"GreenSpray/{camel}-v0"


def bundled_scenario_dir() -> Path | None:
    """The ``scenarios`` package's ``data/`` folder, found without importing the package."""
    try:
        spec = importlib.util.find_spec("scenarios")
    except (ImportError, ValueError):  # pragma: no cover
        return None
    for loc in (spec.submodule_search_locations or []) if spec else []:
        d = Path(loc) / "data"
        if d.is_dir():
            return d
    return None


def _episode_steps(path: Path) -> int | None:
    """Control steps of a file's episode (``episode_length_s`` x 10 Hz), None where the file does
    not give a usable one (the loader then says what is wrong, when the id is made)."""
    from greenspray_env.env import SimConfig

    try:
        import tomllib
    except ImportError:  # pragma: no cover  (Python 3.10)
        try:
            import tomli as tomllib
        except ImportError:
            return None
    try:
        length = tomllib.loads(path.read_text(encoding="utf-8")).get("episode_length_s")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    if isinstance(length, bool) or not isinstance(length, int | float) or not 0 < length < 1e6:
        return None
    return max(1, int(round(length / SimConfig().dt_control_s)))


def scenario_ids(folder: str | Path | None = None) -> dict[str, tuple[str, int | None]]:
    """id -> (scenario name, max_episode_steps) for every ``*.toml`` in ``folder`` (the bundled
    folder by default), sorted by name."""
    d = Path(folder) if folder is not None else bundled_scenario_dir()
    if d is None or not d.is_dir():
        return {}
    out: dict[str, tuple[str, int | None]] = {}
    for f in sorted(d.glob("*.toml")):
        env_id = scenario_id(f.stem)
        if env_id in RESERVED_IDS:
            import warnings

            warnings.warn(f"scenario file {f} is not registered: {env_id} is the id of another env", stacklevel=2)
            continue
        out[env_id] = (f.stem if folder is None else str(f), _episode_steps(f))
    return out


def _register(env_id: str, scenario: str) -> None:
    if env_id in gym.registry:
        return
    # the time limit is each episode's own (EpisodeTimeLimit, from the file when the env is made)
    points = {"entry_point": SCENARIO_ENTRY_POINT, "vector_entry_point": SCENARIO_VECTOR_ENTRY_POINT}
    gym.register(id=env_id, **points, kwargs={"scenario": scenario, "time_limit": True})


def _registered_as(env_id: str) -> str:
    """What an id in the registry stands for, in words: a scenario file, or another env."""
    spec = gym.registry[env_id]
    scenario = spec.kwargs.get("scenario")
    if spec.entry_point == SCENARIO_ENTRY_POINT and isinstance(scenario, str):
        if Path(scenario).suffix == ".toml":
            return str(Path(scenario))
        d = bundled_scenario_dir()
        return f"{d / scenario}.toml (bundled)" if d is not None else f"{scenario}.toml (bundled)"
    what = spec.kwargs.get("template")
    return f"the {what!r} template on generated layouts" if what else f"{spec.entry_point}"


def register_scenario_dir(folder: str | Path) -> list[str]:
    """Register every ``*.toml`` of ``folder`` (by path) as ``GreenSpray/<CamelName>-v0``; returns the ids.

    An id is a file's own or none: where a file's id is already registered for another file (a
    bundled ``oncoming.toml`` for the folder's ``oncoming.toml``) or another env, or two files of
    the folder make one id (``my-cart.toml``, ``my_cart.toml``), nothing of the folder is registered
    and a ``ValueError`` names both (rename the file, or make it with
    ``gymnasium.make("GreenSpray/Scenario-v0", scenario=path)``). Registering a folder again is a no-op."""
    d = Path(folder)
    ids = scenario_ids(d)
    by_id: dict[str, list[Path]] = {}
    for f in sorted(d.glob("*.toml")) if d.is_dir() else ():
        by_id.setdefault(scenario_id(f.stem), []).append(f)
    clashes = [f"{fs[0]} and {fs[1]} both make {env_id}" for env_id, fs in by_id.items()
               if env_id in ids and len(fs) > 1]
    for env_id, (path, _steps) in ids.items():
        if env_id in gym.registry and not _same_file(gym.registry[env_id], path):
            clashes.append(f"{path} would be {env_id}, which is {_registered_as(env_id)}")
    if clashes:
        raise ValueError(f"register_scenario_dir({str(folder)!r}) registered nothing: {'; '.join(clashes)} "
                         "(rename the file, or make it with gymnasium.make('GreenSpray/Scenario-v0', scenario=PATH))")
    for env_id, (path, _steps) in ids.items():
        _register(env_id, path)
    return list(ids)


def _same_file(spec, path: str) -> bool:
    scenario = spec.kwargs.get("scenario")
    if spec.entry_point != SCENARIO_ENTRY_POINT or not isinstance(scenario, str):
        return False
    try:
        return Path(scenario).resolve() == Path(path).resolve()
    except OSError:  # pragma: no cover
        return False


#: id -> (bundled scenario name, max_episode_steps), from the files at import time
SCENARIO_IDS: dict[str, tuple[str, int | None]] = scenario_ids()
#: one id per scenario template on generated layouts (issue 12): id -> (template, max_episode_steps);
#: ``gymnasium.make(id, split="train" | "test")``; GreenSpray/Procedural-v0 takes template=...
PROCEDURAL_IDS: dict[str, tuple[str, int | None]] = {
    env_id.replace("GreenSpray/", "GreenSpray/Procedural"): (name, steps)
    for env_id, (name, steps) in SCENARIO_IDS.items()
    if name in PROCEDURAL_TEMPLATES
}


def register_envs() -> None:
    if "GreenSpray/Greenhouse-v0" not in gym.registry:
        gym.register(
            id="GreenSpray/Greenhouse-v0",
            entry_point="greenspray_env.env:GreenhouseEnv",
            vector_entry_point=VECTOR_ENTRY_POINT,
            max_episode_steps=GREENHOUSE_MAX_STEPS,
        )
    for env_id, (name, _steps) in SCENARIO_IDS.items():
        _register(env_id, name)
    for env_id, (name, _steps) in PROCEDURAL_IDS.items():
        if env_id not in gym.registry:  # each generated episode's own length (scaled to its house)
            gym.register(
                id=env_id, entry_point=PROCEDURAL_ENTRY_POINT, vector_entry_point=PROCEDURAL_VECTOR_ENTRY_POINT,
                kwargs={"template": name, "id_template": name, "time_limit": True},
            )
    if "GreenSpray/Procedural-v0" not in gym.registry:
        # gymnasium.make("GreenSpray/Procedural-v0", template="oncoming", split="train"): each
        # episode's own time limit
        gym.register(
            id="GreenSpray/Procedural-v0", entry_point=PROCEDURAL_ENTRY_POINT,
            vector_entry_point=PROCEDURAL_VECTOR_ENTRY_POINT, kwargs={"time_limit": True},
        )
    if "GreenSpray/Scenario-v0" not in gym.registry:
        # a user's own file: gymnasium.make("GreenSpray/Scenario-v0", scenario="path/to/my.toml");
        # the time limit is the file's episode_length_s
        gym.register(
            id="GreenSpray/Scenario-v0",
            entry_point=SCENARIO_ENTRY_POINT,
            vector_entry_point=SCENARIO_VECTOR_ENTRY_POINT,
            kwargs={"time_limit": True},
        )
