"""Env wrappers for training: a mix of scenarios behind one env, and a fixed list of held-out episodes.

``ScenarioMixEnv`` trains one policy on all the scenarios: at each reset it draws one scenario id
from its own seeded generator (``self.np_random``) and hands that scenario's env a seed drawn from
the same generator, so a seed fixes the whole sequence of episodes, bit for bit. Every scenario env
keeps its own registered time limit. ``EpisodeList`` replays a fixed list of ``(seed, options)``
resets (the evaluation episodes), from the start again after :meth:`EpisodeList.rewind`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import greenspray_env  # noqa: F401  (registers the ids)

#: The name ``train.py --env`` takes for the scenario mix.
MIX_NAME = "mix"

def _mix_ids() -> tuple[str, ...]:
    import scenarios
    from greenspray_env.registration import scenario_id

    return tuple(scenario_id(n) for n in scenarios.available())


#: The scenario ids of the mix: one per file of ``scenarios.available()``, in its (sorted) order (an
#: index into this tuple names a scenario); a file dropped into ``scenarios/data/`` joins the mix.
SCENARIO_IDS: tuple[str, ...] = _mix_ids()


def registered_scenario_ids() -> list[str]:
    """The ids of :data:`SCENARIO_IDS` that are registered (all of them once ``greenspray_env`` is imported)."""
    return [i for i in SCENARIO_IDS if i in gym.registry]


def env_slug(env_id: str) -> str:
    """``GreenSpray/LateralCrossing-v0`` -> ``GreenSpray_LateralCrossing-v0`` (safe in a path)."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in env_id)


class ScenarioMixEnv(gym.Env):
    """One env over several registered ids: each episode is one scenario, drawn from ``self.np_random``.

    ``reset(options={"scenario_index": k})`` picks scenario ``k`` instead of drawing it (the
    evaluation uses this to cover every scenario equally). ``info["scenario_id"]`` names the
    scenario of the running episode. All the ids must share one observation and action space.

    - ``weights``: one non-negative number per id (in ``env_ids`` order), or a mapping from id (or
      bundled scenario name, e.g. ``"route"``) to weight; ids left out weigh 1.
    - ``balance``: ``"episodes"`` (default): each episode's scenario is drawn with probability
      proportional to its weight; ``"steps"``: the scenario whose share of the env steps run so far
      lies furthest below its weight's share is next (ties drawn), so a scenario with long episodes
      (``coverage``: up to 3,000 steps) gets its weight's share of the steps, not of the episodes.
    - ``random_start``: a mapping from id (or name) to the probability that its episode starts at a
      random point along the route (the env's reset option ``route_start="random"``), for
      ``route`` and ``coverage``, whose turns come late in the episode otherwise. Drawn episodes
      only: an explicit ``scenario_index`` (the evaluation) starts where the scenario does.
    - ``procedural``: ``"train"`` (or ``"test"``): the mix of the scenario templates on generated
      layouts of that split (``GreenSpray/Procedural<Name>-v0``, a layout drawn per episode)
      instead of the bundled scenarios; ``weights`` and ``random_start`` take the same names.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        env_ids: Sequence[str] | None = None,
        weights: Sequence[float] | Mapping[str, float] | None = None,
        balance: str = "episodes",
        random_start: Mapping[str, float] | None = None,
        procedural: str | None = None,
        **kwargs: Any,
    ):
        if procedural is not None:
            from greenspray_env.registration import PROCEDURAL_IDS

            if env_ids is not None:
                raise ValueError("give the mix env_ids or procedural (a split), not both")
            if procedural not in ("train", "test"):
                raise ValueError(f"procedural must be a split, 'train' or 'test', got {procedural!r}")
            env_ids = [i for i in PROCEDURAL_IDS if i in gym.registry]
            kwargs = {**kwargs, "split": procedural}
        ids = list(env_ids) if env_ids is not None else registered_scenario_ids()
        if not ids:
            raise ValueError(
                "the scenario mix has no env: none of the scenario ids is registered "
                f"({', '.join(SCENARIO_IDS)}); is the `scenarios` package installed?"
            )
        self.env_ids = tuple(ids)
        self.envs = [gym.make(i, **kwargs) for i in self.env_ids]
        self.observation_space = self.envs[0].observation_space
        self.action_space = self.envs[0].action_space
        for i, e in zip(self.env_ids, self.envs, strict=True):
            if e.observation_space != self.observation_space or e.action_space != self.action_space:
                raise ValueError(f"{i} has other spaces than {self.env_ids[0]}; a mix needs one observation space")
        if balance not in ("episodes", "steps"):
            raise ValueError(f"balance must be 'episodes' or 'steps', got {balance!r}")
        self.balance = balance
        self.start_p = np.zeros(len(ids))
        for key, p in (random_start or {}).items():
            if not (isinstance(p, int | float) and 0.0 <= p <= 1.0):
                raise ValueError(f"random_start[{key!r}] must be a probability in [0, 1], got {p!r}")
            self.start_p[self._index(key, "random_start")] = float(p)
        if isinstance(weights, Mapping):
            w = np.ones(len(ids))
            for key, v in weights.items():
                w[self._index(key, "weights")] = v
            weights = list(w)
        if weights is None:
            self.p = np.full(len(ids), 1.0 / len(ids))
        else:
            w = np.asarray(weights, dtype=float)
            if w.shape != (len(ids),) or np.any(w < 0) or w.sum() <= 0:
                raise ValueError(f"weights must be {len(ids)} non-negative numbers, not all zero; got {weights!r}")
            self.p = w / w.sum()
        self.current = 0
        self.steps_run = np.zeros(len(ids), dtype=np.int64)

    def _index(self, key: str, what: str) -> int:
        """The position of an id, or of a bundled scenario name (``"route"``), in ``env_ids``."""
        from greenspray_env.registration import PROCEDURAL_IDS
        from greenspray_env.registration import SCENARIO_IDS as NAMES

        for k, i in enumerate(self.env_ids):
            if key == i or key == NAMES.get(i, PROCEDURAL_IDS.get(i, (None,)))[0]:
                return k
        raise ValueError(f"{what}: {key!r} is not in the mix; valid: {', '.join(self.env_ids)}")

    def _draw(self) -> int:
        if self.balance == "episodes":
            return int(self.np_random.choice(len(self.envs), p=self.p))
        live = self.p > 0
        deficit = np.where(live, self.steps_run / max(1, self.steps_run.sum()) - self.p, np.inf)
        best = np.flatnonzero(deficit <= deficit.min() + 1e-12)
        return int(best[self.np_random.integers(len(best))]) if len(best) > 1 else int(best[0])

    @property
    def active(self) -> gym.Env:
        return self.envs[self.current]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        k = options.pop("scenario_index", None)
        self.current = self._draw() if k is None else int(k) % len(self.envs)
        sub_seed = int(self.np_random.integers(2**31 - 1))
        if k is None and self.start_p[self.current] > 0 and self.np_random.random() < self.start_p[self.current]:
            options.setdefault("route_start", "random")
        obs, info = self.active.reset(seed=sub_seed, options=options or None)
        info["scenario_id"] = self.env_ids[self.current]
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.active.step(action)
        self.count_step()
        info["scenario_id"] = self.env_ids[self.current]
        return obs, reward, terminated, truncated, info

    def count_step(self) -> None:
        """One env step of the running scenario, for ``balance="steps"``. ``step`` calls it; so does
        the native vector env (greenspray_env.vector), which steps :attr:`active` itself."""
        self.steps_run[self.current] += 1

    def render(self):
        return self.active.render()

    def close(self) -> None:
        for e in self.envs:
            e.close()


class EpisodeList(gym.Wrapper):
    """Resets replay ``episodes`` (a list of ``(seed, options)``) in order, cycling; :meth:`rewind` restarts.

    Whatever seed or options the caller passes to ``reset`` are ignored: the list decides.
    """

    def __init__(self, env: gym.Env, episodes: Sequence[tuple[int, dict[str, Any] | None]]):
        super().__init__(env)
        if not episodes:
            raise ValueError("EpisodeList needs at least one (seed, options) pair")
        self.episodes = [(int(s), dict(o) if o else None) for s, o in episodes]
        self._next = 0

    def rewind(self) -> None:
        self._next = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        s, o = self.episodes[self._next % len(self.episodes)]
        self._next += 1
        return self.env.reset(seed=s, options=o)


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """A registered id, or :data:`MIX_NAME` for the mix of every registered scenario."""
    if env_id == MIX_NAME:
        return ScenarioMixEnv(**kwargs)
    if env_id not in gym.registry:
        valid = sorted(i for i in gym.registry if i.startswith("GreenSpray/"))
        raise ValueError(f"unknown env {env_id!r}; valid: {MIX_NAME}, {', '.join(valid)}")
    return gym.make(env_id, **kwargs)


def eval_episodes(env_id: str, n: int, first_seed: int) -> list[tuple[int, dict[str, Any] | None]]:
    """``n`` held-out episodes: seeds ``first_seed ..``; for the mix, the scenarios in turn."""
    if env_id == MIX_NAME:
        return [(first_seed + k, {"scenario_index": k}) for k in range(n)]
    return [(first_seed + k, None) for k in range(n)]
