"""scenarios: the paper's six test scenarios (section 5), plus route and coverage, as data files.

``load(name_or_path)`` reads a bundled scenario (``available()`` lists them) or a TOML file and
returns a validated, frozen :class:`Scenario`, which the env samples at each reset; ``judge``
applies a scenario's pass criteria to an episode record. See ``scenarios/README.md``.
"""

from scenarios.criteria import CRITERIA, Verdict, judge, step_record
from scenarios.env_factory import make_env
from scenarios.loader import (
    ActorTemplate,
    CartStart,
    EventTemplate,
    Scenario,
    ScenarioError,
    available,
    load,
    loads,
    parse,
)
from scenarios.record import CriteriaConfig, Episode

__all__ = [
    "CRITERIA",
    "ActorTemplate",
    "CartStart",
    "CriteriaConfig",
    "Episode",
    "EventTemplate",
    "Scenario",
    "ScenarioError",
    "Verdict",
    "available",
    "judge",
    "load",
    "loads",
    "make_env",
    "parse",
    "step_record",
]
