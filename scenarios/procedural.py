"""Scenario templates on generated layouts, with a train/test split of layout seeds (ours).

:class:`ProceduralSource` is the episode source of the ``GreenSpray/Procedural-v0`` ids: at each
reset it picks a layout of its split (from the env's generator, or the ``layout_seed`` reset option),
generates it (:func:`greenspray_env.procedural.generate_layout`), places the template's situation on
it (:func:`scenarios.templates.place`) and draws the episode from that scenario.

Splits (layout seeds; ``layout_seed`` and ``--layouts test:a:b`` count from 0 within a split):

* ``train``: layout index k is generator seed k, for k in 0 .. 999,999;
* ``test``: layout index k is generator seed 1,000,000,000 + k, for k in 0 .. 999,999.

The two never share a layout. A layout a template cannot be placed on (coverage on a house with
dead-end aisles, codirectional without a wide aisle) gives way to the next index of the split, so
index k means "the first placeable layout at or after k"; ``info`` of the episode names the index
actually used (``episode.meta["layout_index"]``, ``["layout_seed"]``). A sweep over a range of
indexes (``evaluate.py --layouts``) runs each template only on the layouts of the range it places
on (:func:`places`), each once: skipping ahead there would run one layout several times.

A scenario name ``"oncoming@test:12"`` (template @ split : index) loads as that scenario
(:func:`load_placed`): the harness and ``evaluate.py --layouts`` run such names like any other.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import replace
from types import MappingProxyType

import numpy as np

from greenspray_env.cart import CartConfig
from greenspray_env.env import EpisodeSource, EpisodeSpec
from greenspray_env.procedural import LayoutSpec, generate_layout

SPLITS: dict[str, int] = {"train": 0, "test": 1_000_000_000}
SPLIT_SIZE = 1_000_000
#: how far past an unplaceable layout index the source looks for the next placeable one
MAX_SKIP = 50


def split_seed(split: str, index: int) -> int:
    """The generator seed of layout ``index`` of a split."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
    if isinstance(index, bool) or not isinstance(index, int | np.integer) or not 0 <= index < SPLIT_SIZE:
        raise ValueError(f"layout index must be a whole number in 0 .. {SPLIT_SIZE - 1}, got {index!r}")
    return SPLITS[split] + int(index)


def placed(template: str, split: str, index: int, spec: LayoutSpec | None = None, cart: CartConfig | None = None):
    """(scenario, index used): the template on the first placeable layout of ``split`` at or after ``index``.

    ``cart``: the cart the scenario is checked for (the default cart where None); the layouts are
    ``spec``'s, so give a spec drawn for the same cart (``LayoutSpec(cart=cart)``)."""
    from scenarios.templates import TemplateError, place

    split_seed(split, index)  # the split and the index, checked before any work
    stop = min(index + MAX_SKIP, SPLIT_SIZE)  # near the split's end there are fewer to look at
    last = None
    for k in range(index, stop):
        seed = split_seed(split, k)
        try:
            sc = place(template, generate_layout(seed, spec), cart_config=cart)
        except TemplateError as e:
            last = e
            continue
        name = f"{template}@{split}:{k}"
        return replace(sc, name=name, source=f"{template} template on {split} layout {k} (seed {seed})"), k
    raise ValueError(f"template {template!r} places on none of {split} layouts {index}..{stop - 1}: {last}")


def places(template: str, split: str, index: int, spec: LayoutSpec | None = None,
           cart: CartConfig | None = None) -> bool:
    """Whether the template places on layout ``index`` of ``split`` itself (no skipping ahead)."""
    from scenarios.templates import TemplateError, place

    try:
        place(template, generate_layout(split_seed(split, index), spec), cart_config=cart)
    except TemplateError:
        return False
    return True


def placeable(templates, split: str, start: int, stop: int, spec: LayoutSpec | None = None,
              progress=None, cart: CartConfig | None = None) -> dict[str, list[int]]:
    """Per template, the layouts ``start .. stop - 1`` of ``split`` it places on (each layout
    generated once for all the templates). ``progress(done, total)`` is told every 25 layouts."""
    from scenarios.templates import TemplateError, place

    split_seed(split, start)  # the split and the bounds, checked before any work
    if stop <= start or stop > SPLIT_SIZE:
        raise ValueError(f"layouts {start}..{stop - 1} of {split!r}: expected 0 <= start < stop <= {SPLIT_SIZE}")
    out: dict[str, list[int]] = {t: [] for t in templates}
    for k in range(start, stop):
        layout = generate_layout(split_seed(split, k), spec)
        for t in out:
            try:
                place(t, layout, cart_config=cart)
            except TemplateError:
                continue
            out[t].append(k)
        if progress is not None and (k - start + 1) % 25 == 0 and k + 1 < stop:
            progress(k - start + 1, stop - start)
    return out


def parse_placed_name(name: str) -> tuple[str, str, int] | None:
    """``"oncoming@test:12"`` -> ("oncoming", "test", 12); None for any other name."""
    if "@" not in name:
        return None
    template, _, rest = name.partition("@")
    split, _, idx = rest.partition(":")
    from scenarios.templates import TEMPLATES

    if template not in TEMPLATES or split not in SPLITS or not idx.isdigit():
        raise ValueError(f"scenario {name!r}: expected TEMPLATE@SPLIT:INDEX with a template of "
                         f"{', '.join(TEMPLATES)}, a split of {', '.join(SPLITS)} and a whole index")
    return template, split, int(idx)


def load_placed(name: str):
    """The scenario a ``TEMPLATE@SPLIT:INDEX`` name stands for (on the default LayoutSpec)."""
    template, split, index = parse_placed_name(name)  # type: ignore[misc]
    return placed(template, split, index)[0]


class ProceduralSource(EpisodeSource):
    """Episodes of one template on the layouts of one split (module docstring)."""

    accepts_layout_seed = True
    reset_options = ("layout_seed",)  # the env's reset(options=...) check accepts it (greenspray_env.env)

    def __init__(self, template: str, split: str = "train", spec: LayoutSpec | None = None, cache: int = 16,
                 cart: CartConfig | None = None) -> None:
        from scenarios.templates import TEMPLATES

        if template not in TEMPLATES:
            raise ValueError(f"template must be one of {', '.join(TEMPLATES)}, got {template!r}")
        if split not in SPLITS:
            raise ValueError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
        self.template, self.split, self.spec, self.cart = template, split, spec, cart
        self._cache: OrderedDict[int, tuple] = OrderedDict()
        self._cache_size = cache

    def scenario(self, index: int):
        """(scenario, index used) for layout ``index`` of the split (cached)."""
        if index not in self._cache:
            self._cache[index] = placed(self.template, self.split, index, self.spec, self.cart)
            while len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        return self._cache[index]

    def sample(self, rng: np.random.Generator, scenario_seed: int | None = None,
               layout_seed: int | None = None) -> EpisodeSpec:
        index = int(rng.integers(SPLIT_SIZE)) if layout_seed is None else layout_seed
        split_seed(self.split, index)  # a bad index is refused here, with the range
        sc, used = self.scenario(index)
        ep = sc.sample(rng, scenario_seed)
        # plain dicts (a mappingproxy does not pickle, and an env on a generated layout must)
        meta = {k: dict(v) if isinstance(v, MappingProxyType) else v for k, v in ep.meta.items()}
        meta.update(template=self.template, split=self.split, layout_index=used,
                    layout_seed=SPLITS[self.split] + used, scenario=self.template)
        return replace(ep, name=sc.name, meta=meta)

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_cache"] = OrderedDict()  # regenerated on demand: same seeds, same layouts
        return state
