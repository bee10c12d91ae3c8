"""``make_env``: the entry point the scenario ids are registered with.

``gymnasium.make("GreenSpray/Oncoming-v0")`` calls ``make_env(scenario="oncoming")``; a user's file
goes through ``gymnasium.make("GreenSpray/Scenario-v0", scenario="path/to/my.toml")``. Every
scenario and procedural id is registered with ``time_limit=True`` and no ``max_episode_steps``:
the env is wrapped in an :class:`~greenspray_env.env.EpisodeTimeLimit`, so each episode is
truncated at its own length (``episode_length_s``, scaled to the house on generated layouts) at
the env's control rate, in the single env and in the native vector env alike.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import gymnasium as gym

from greenspray_env.cart import CartConfig
from greenspray_env.env import EpisodeTimeLimit, GreenhouseEnv, _config
from greenspray_env.vector import GreenhouseVectorEnv, check_render_mode
from scenarios.loader import Scenario, load


def make_env(scenario: str | Path | Scenario | None = None, time_limit: bool = False, **env_kwargs: Any) -> gym.Env:
    """A :class:`GreenhouseEnv` that draws its episodes from ``scenario`` (a bundled name, a file
    path or a loaded :class:`Scenario`); other keyword arguments go to the env (``cart``,
    ``sensors``, ``safety``, ``reward``, ``sim``, ``render_mode``). With ``time_limit`` the env is
    wrapped in an ``EpisodeTimeLimit``: each episode truncated at its own length."""
    if scenario is None:
        raise TypeError("make_env needs scenario=<bundled name or path to a .toml file>")
    for key in ("episodes", "layout", "route", "start_pose", "actors"):
        if key in env_kwargs:
            raise TypeError(f"{key!r} comes from the scenario file; edit the file (or a copy) instead")
    cart = env_kwargs.get("cart")
    # the file is checked against the cart the env drives (its top speed, its size), as the loader checks it
    sc = load(scenario, cart_config=None if cart is None else _config(CartConfig, cart, "cart"))
    env: gym.Env = GreenhouseEnv(episodes=sc, **env_kwargs)
    if time_limit:
        env = EpisodeTimeLimit(env)
    return env


def make_vec_env(
    num_envs: int = 1,
    scenario: str | Path | Scenario | None = None,
    time_limit: bool = False,
    max_episode_steps: int | None = None,
    autoreset_mode: str = "next_step",
    info_level: str = "minimal",
    **env_kwargs: Any,
) -> GreenhouseVectorEnv:
    """The native vector env over ``num_envs`` copies of :func:`make_env`'s env (the scenario ids'
    ``vector_entry_point``): ``gymnasium.make_vec("GreenSpray/Oncoming-v0", num_envs=16,
    vectorization_mode="vector_entry_point")``."""
    if scenario is None:
        raise TypeError("make_vec_env needs scenario=<bundled name or path to a .toml file>")
    check_render_mode(env_kwargs.get("render_mode"))
    cart = env_kwargs.get("cart")
    # the file is checked against the cart the sub-envs drive, as make_env checks it (a new user's trial:
    # the native vector env took a route too tight for a longer cart that gym.make refused)
    sc = load(scenario, cart_config=None if cart is None else _config(CartConfig, cart, "cart"))
    make_env(sc, time_limit=time_limit, **env_kwargs).close()  # bad keyword arguments fail here, once
    return GreenhouseVectorEnv(
        num_envs,
        env_fn=lambda: make_env(sc, time_limit=time_limit, **env_kwargs),
        max_episode_steps=max_episode_steps,
        autoreset_mode=autoreset_mode,
        info_level=info_level,
    )


def make_procedural_env(
    template: str | None = None,
    split: str = "train",
    spec: Any = None,
    time_limit: bool = False,
    id_template: str | None = None,
    **env_kwargs: Any,
) -> gym.Env:
    """A :class:`GreenhouseEnv` on generated layouts: ``template`` (a bundled scenario's name) placed on
    a layout of ``split`` ("train" or "test", see :mod:`scenarios.procedural`) drawn at each reset;
    ``options={"layout_seed": k}`` fixes the layout to index k of the split. ``spec``: a
    :class:`~greenspray_env.procedural.LayoutSpec` (or a mapping of its fields). With a ``cart`` other
    than the default, the layouts are drawn for it (``LayoutSpec.cart``) and the template placed for
    it; where the spec's ranges cannot hold it, a one-line ``ValueError`` says which. With ``time_limit``
    each episode is truncated at its own length (``EpisodeTimeLimit``). ``id_template``: the template a
    per-template id (``GreenSpray/Procedural<Template>-v0``) stands for; another ``template`` is refused."""
    from scenarios.procedural import ProceduralSource
    from scenarios.templates import TEMPLATES

    if template is None:
        raise TypeError(f"GreenSpray/Procedural-v0 needs template=<one of {', '.join(TEMPLATES)}>")
    if id_template is not None and template != id_template:
        raise TypeError(
            f"this id is the {id_template!r} template's; template={template!r} asks for another: use its own id "
            f"or GreenSpray/Procedural-v0 with template={template!r}"
        )
    for key in ("episodes", "layout", "route", "start_pose", "actors"):
        if key in env_kwargs:
            raise TypeError(f"{key!r} comes from the template and the generated layout")
    cart = env_kwargs.get("cart")
    cart = None if cart is None else _config(CartConfig, cart, "cart")
    cart = None if cart == CartConfig() else cart  # the default cart: the layouts and placements as ever
    spec = _spec_for_cart(spec, cart)
    if cart is not None:
        _probe(spec, split)
    source = ProceduralSource(template, split, spec, cart=cart)
    env: gym.Env = GreenhouseEnv(episodes=source, **env_kwargs)
    if time_limit:  # each generated episode's own length (scaled to its house), not the template file's
        env = EpisodeTimeLimit(env)
    return env


def _spec_for_cart(spec: Any, cart: CartConfig | None):
    """The LayoutSpec of a procedural env that drives ``cart`` (None: the default cart): ``spec``
    (a LayoutSpec, a mapping of its fields, or None for the defaults) with ``cart`` as the cart its
    houses are drawn for (aisles wide enough, reachable at its turning radius). A spec that cannot
    hold the cart, or that names another cart, is refused in one line."""
    from dataclasses import replace

    from greenspray_env.procedural import LayoutSpec, LayoutSpecError, headland_for_cart_m, spec_from_mapping

    if cart is None:
        return spec_from_mapping(spec) if isinstance(spec, dict) else spec
    try:
        if isinstance(spec, dict):
            return spec_from_mapping(spec, cart=cart)
        if spec is None:
            return LayoutSpec(cart=cart)
        if isinstance(spec, LayoutSpec) and spec.cart not in (CartConfig(), cart):
            raise TypeError("spec.cart differs from the env's cart: the layouts are drawn for the cart the env drives; "
                            "leave spec.cart out (or give the same cart)")
        return replace(spec, cart=cart) if isinstance(spec, LayoutSpec) else spec
    except LayoutSpecError as e:
        floor = cart.width_m + 0.15
        wider = {f: [round(max(lo, floor), 2), round(max(hi, floor), 2)] for f in
                 ("aisle_width_m", "side_aisle_width_m", "wide_aisle_width_m") if f in e.fields
                 for lo, hi in [getattr(LayoutSpec(), f)]}
        need = headland_for_cart_m(cart)  # and headlands it can turn in, where the default range is shallow for it
        if wider and LayoutSpec().headland_width_m[0] < need:
            wider["headland_width_m"] = [need, max(LayoutSpec().headland_width_m[1], need + 1.5)]
        hint = f" (e.g. spec={wider})" if wider else ""
        raise ValueError(f"no generated layout can hold this cart ({cart.width_m:g} m wide): " + "; ".join(e.problems)
                         + f"; give spec= ranges that fit it{hint}") from None


@functools.lru_cache(maxsize=32)
def _probe(spec: Any, split: str) -> None:
    """The first layout of the split, drawn once per spec: a spec that draws no house for its cart is
    refused when the env is made, in one line, not at each reset."""
    from greenspray_env.procedural import LayoutSpecError, generate_layout
    from scenarios.procedural import split_seed

    try:
        generate_layout(split_seed(split, 0), spec)
    except LayoutSpecError as e:
        raise ValueError(f"no generated layout fits this cart ({spec.cart.width_m:g} m wide, turning radius "
                         f"{spec.cart.min_turn_radius_m:.2f} m): {'; '.join(e.problems)}; give spec= ranges that fit "
                         f"it (fields: {', '.join(e.fields)})") from None


def make_procedural_vec_env(
    num_envs: int = 1,
    max_episode_steps: int | None = None,
    autoreset_mode: str = "next_step",
    info_level: str = "minimal",
    **kwargs: Any,
) -> GreenhouseVectorEnv:
    """The native vector env over ``num_envs`` copies of :func:`make_procedural_env`'s env (the
    procedural ids' ``vector_entry_point``; ``kwargs`` as :func:`make_procedural_env` takes them)."""
    check_render_mode(kwargs.get("render_mode"))
    make_procedural_env(**kwargs).close()  # bad keyword arguments fail here, once
    return GreenhouseVectorEnv(
        num_envs,
        env_fn=lambda: make_procedural_env(**kwargs),
        max_episode_steps=max_episode_steps,
        autoreset_mode=autoreset_mode,
        info_level=info_level,
    )
