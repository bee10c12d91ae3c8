"""The one interface every policy offers the harness, and the registry of policy names.

A policy is anything with ``reset(obs, info)`` and ``act(obs, info) -> action`` (the env's
normalised action). ``info`` at reset carries the static map a real cart would be given
(``layout``, ``route_xy``, ``cart_config``, ``cruise_speed_mps``); at each step the perception
list, the cart's own state and the route-relative figures. Policies see nothing else.

Optional: a policy that plans its own path exposes it after ``reset`` as ``reference_xy`` ((N, 2),
world frame); the harness then measures its tracking error against that path (the task's route
otherwise). The cross-track error against the task's route is recorded for every policy.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    def reset(self, obs: np.ndarray, info: dict[str, Any]) -> None: ...

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray: ...


def _stack(arg: str | None, **kw: Any) -> Policy:
    from planners.control import make_tracker
    from planners.stack import PaperStack, StackConfig

    tracker = arg or "pure_pursuit"
    try:
        make_tracker(tracker)
    except ValueError as e:
        raise ValueError(f"policy 'stack:{tracker}': {e}") from None
    return PaperStack(StackConfig(tracker=tracker))


def _blind(arg: str | None, **kw: Any) -> Policy:
    from baselines.blind import BlindCruise

    return BlindCruise()


def _sb3(algo: str) -> Callable[..., Policy]:
    def make(arg: str | None, **kw: Any) -> Policy:
        from baselines.sb3_policy import SB3Policy

        if not arg:
            raise ValueError(f"policy '{algo}' needs a model path: '{algo}:path/to/model.zip' (or '{algo}:shipped')")
        if arg == "shipped":
            arg = str(shipped_model(algo))
        elif not Path(arg).is_file():
            raise ValueError(f"policy '{algo}:{arg}': no model file at {arg!r}")
        policy = SB3Policy.load(algo, arg)
        problems = policy.harness_problems()  # found here, before the sweep, not in every episode's record
        if problems:
            raise ValueError(
                f"policy '{algo}:{arg}': {'; '.join(problems)} (the harness drives every policy on the "
                "default cart, sensors and simulation; evaluate this model on an env with its options instead)"
            )
        return policy

    return make


def shipped_model(algo: str) -> Path:
    """The model ``{algo}:shipped`` stands for (``baselines/models/shipped.json``'s best seed)."""
    from baselines.sb3_policy import shipped_model as best

    try:
        return best(algo)
    except FileNotFoundError as e:
        raise ValueError(str(e)) from None


#: name -> factory(argument after the colon). "stack:stanley" picks the stack's tracker.
POLICIES: dict[str, Callable[..., Policy]] = {
    "stack": _stack,
    "blind": _blind,
    "ppo": _sb3("ppo"),
    "sac": _sb3("sac"),
    "td3": _sb3("td3"),
}


def _valid_specs() -> list[str]:
    """The forms of every policy name, ``ALGO:shipped`` only where a shipped model exists for it."""
    out = []
    for name in sorted(POLICIES):
        if name == "stack":
            out.append("stack[:TRACKER]")
        elif name in ("ppo", "sac", "td3"):
            try:
                shipped_model(name)
                out.append(f"{name}:MODEL.zip|shipped")
            except ValueError:
                out.append(f"{name}:MODEL.zip")
        else:
            out.append(name)
    return out


#: policies that take nothing after a colon (``blind:mpc`` once ran, and was recorded, as a policy of its own)
NO_ARGUMENT = ("blind",)


def parse_policy(spec: str) -> tuple[str, str | None]:
    name, sep, arg = spec.partition(":")
    if name not in POLICIES:
        raise ValueError(f"unknown policy {spec!r}; valid: {', '.join(_valid_specs())}")
    if sep and not arg.strip():
        raise ValueError(f"policy {spec!r}: nothing after the ':' (valid: {', '.join(_valid_specs())})")
    if arg and name in NO_ARGUMENT:
        raise ValueError(f"policy {spec!r}: {name} takes no argument (write {name!r})")
    return name, (arg or None)


def make_policy(spec: str) -> Policy:
    """A policy from its name, e.g. ``"stack"``, ``"stack:mpc"``, ``"blind"``, ``"ppo:runs/x/best.zip"``."""
    name, arg = parse_policy(spec)
    return POLICIES[name](arg)
