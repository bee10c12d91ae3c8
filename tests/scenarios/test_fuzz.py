"""Fuzzing the scenario loader with mutants of the bundled files (issue 15, item 7).

Each case takes a bundled TOML file and applies one to three mutations to its text: a value
replaced by another of any type or size (huge, tiny, negative, inf, nan, strings, arrays, tables),
a number scaled or shifted, a key renamed, deleted or added, a table header changed, or the
file cut short. Each mutant must be either refused with a :class:`ScenarioError` whose every
problem names a field (or says the TOML does not parse, with its position), or load into a
scenario whose reset observation lies in the env's observation space; either within 1 s of CPU.
Anything else (another exception, a hang) fails the test.

The default run tries 300 mutants; ``pytest -m slow`` runs 2,000. With ``GREENSPRAY_FUZZ_REPORT=path``
the outcome counts are written there as JSON (the figures in the README's reliability section).
"""

import json
import math
import os
import re
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import scenarios
from greenspray_env import GreenhouseEnv
from scenarios import ScenarioError

DATA = Path(scenarios.loader.__file__).parent / "data"
FILES = {p.stem: p.read_text() for p in sorted(DATA.glob("*.toml"))}
ASSIGN = re.compile(r"^(?P<key>[A-Za-z_][A-Za-z0-9_]*)(?P<eq>\s*=\s*)(?P<value>[^#\n]*?)(?P<rest>\s*(#.*)?)$", re.M)
NUMBER = re.compile(r"(?<![\w.])-?\d+(\.\d+)?([eE][-+]?\d+)?(?![\w.])")
HEADER = re.compile(r"^\[\[?[A-Za-z_.]+\]\]?\s*$", re.M)
KNOWN_KEYS = sorted(
    set().union(
        scenarios.loader.TOP_KEYS,
        scenarios.loader.CART_KEYS,
        scenarios.loader.ACTOR_KEYS,
        scenarios.loader.EVENT_KEYS,
        scenarios.loader.LAYOUT_KEYS,
        scenarios.loader.ROUTE_KEYS,
    )
)
PROBLEM = re.compile(r"^(not valid TOML: .*\(at (line \d+, column \d+|end of document)\)|[A-Za-z_][\w.\[\]/]*: \S.*)$")

toml_number = st.one_of(
    st.sampled_from(["0", "-1", "1e300", "-1e300", "1e-300", "inf", "-inf", "nan", "1e6", "1e9", "6e6", "100000"]),
    st.integers(-(10**30), 10**30).map(str),
    st.floats(allow_nan=False, allow_infinity=False, width=64).map(repr),
)
toml_value = st.one_of(
    toml_number,
    st.sampled_from(['"x"', '""', "true", "false", "[]", "{}", "[[]]", '["a", "b"]', "[1, 2, 3]", "[[1, 2], [1]]"]),
    st.lists(toml_number, min_size=0, max_size=3).map(lambda xs: "[" + ", ".join(xs) + "]"),
    st.lists(st.lists(toml_number, min_size=2, max_size=2), min_size=1, max_size=3).map(
        lambda ps: "[" + ", ".join("[" + ", ".join(p) + "]" for p in ps) + "]"
    ),
)


def _pick(data, seq, what):
    return seq[data.draw(st.integers(0, len(seq) - 1), label=what)] if seq else None


def _mutate(data, text: str) -> str:
    op = data.draw(st.sampled_from(["value", "scale", "key", "drop", "add", "header", "truncate"]), label="op")
    if op == "truncate":
        return text[: data.draw(st.integers(0, len(text)), label="cut")]
    if op == "header":
        m = _pick(data, list(HEADER.finditer(text)), "header")
        if m is None:
            return text
        new = data.draw(st.sampled_from(["", "[cart]", "[route]", "[[actors]]", "[layout]", "[nonsense]", "[[cart]]"]))
        return text[: m.start()] + new + text[m.end() :]
    if op == "scale":
        m = _pick(data, list(NUMBER.finditer(text)), "number")
        if m is None:
            return text
        v = float(m.group())
        factor = data.draw(st.sampled_from([0.0, -1.0, 0.5, 0.9, 1.1, 2.0, 10.0, 1e3, 1e6]), label="factor")
        shift = data.draw(st.sampled_from([0.0, 0.0, 0.05, -0.05, 0.5, -0.5, 3.0]), label="shift")
        return text[: m.start()] + repr(v * factor + shift) + text[m.end() :]
    m = _pick(data, list(ASSIGN.finditer(text)), "assignment")
    if m is None:
        return text
    if op == "value":
        line = m.group("key") + m.group("eq") + data.draw(toml_value, label="value") + m.group("rest")
    elif op == "key":
        line = data.draw(st.sampled_from([*KNOWN_KEYS, "raduis", "x"]), label="key") + m.group("eq") + m.group("value")
    elif op == "drop":
        line = ""
    else:  # add a line after this one: a known or unknown key with any value
        key = data.draw(st.sampled_from([*KNOWN_KEYS, "typo_m"]), label="new key")
        line = m.group() + "\n" + key + " = " + data.draw(toml_value, label="new value")
    return text[: m.start()] + line + text[m.end() :]


OUTCOMES: Counter = Counter()


def _check_mutant(text: str, retry: bool = True) -> str:
    t0 = time.process_time()
    try:
        sc = scenarios.loads(text, source="mutant.toml")
    except ScenarioError as e:
        outcome = "refused"
        assert e.problems, "a ScenarioError with no problem listed"
        for p in e.problems:
            assert PROBLEM.match(p), f"a problem that names no field: {p!r}"
        assert str(e).startswith("invalid scenario file mutant.toml:")
    else:
        outcome = "accepted"
        env = GreenhouseEnv(episodes=sc)
        for seed in (0, 1):
            obs, info = env.reset(seed=seed)
            assert env.observation_space.contains(obs), f"reset observation outside the space: {obs}"
            assert np.all(np.isfinite(obs))
            obs, reward, *_ = env.step(np.array([0.5, 0.0], np.float32))
            assert math.isfinite(reward)
    cpu = time.process_time() - t0
    if cpu >= 1.0 and retry:  # a one-time cost of the process (a kernel compiled for new types) is not the
        return _check_mutant(text, retry=False)  # mutant's: a mutant that is slow is slow the second time too
    assert cpu < 1.0, f"{outcome} after {cpu:.2f} s of CPU (limit 1 s)"
    return outcome


def _fuzz(data):
    name = data.draw(st.sampled_from(sorted(FILES)), label="file")
    text = FILES[name]
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        text = _mutate(data, text)
    OUTCOMES[_check_mutant(text)] += 1


def _report():
    path = os.environ.get("GREENSPRAY_FUZZ_REPORT")
    if path:
        Path(path).write_text(json.dumps(dict(OUTCOMES), indent=2))


_FUZZ_SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@settings(max_examples=300, **_FUZZ_SETTINGS)
@given(st.data())
def test_mutants_of_the_bundled_files_are_refused_by_field_or_load_into_a_sound_world(data):
    _fuzz(data)


@pytest.mark.slow
@settings(max_examples=2000, **_FUZZ_SETTINGS)
@given(st.data())
def test_two_thousand_mutants(data):
    _fuzz(data)


@pytest.fixture(scope="module", autouse=True)
def _write_report():
    # warm: the first env of a process loads the compiled kernels (about 1 s, once), not the mutant's cost
    for name in FILES:
        env = GreenhouseEnv(episodes=scenarios.load(name))
        env.reset(seed=0)
        env.step(np.array([0.5, 0.0], np.float32))
    OUTCOMES.clear()
    yield
    _report()


def test_the_bundled_files_themselves_load_and_reset_inside_the_space():
    for text in FILES.values():
        assert _check_mutant(text) == "accepted"
