"""No traceback for any value a user can type (issue 44).

A property-based test over the schema's keys (:func:`sphale.config.docs.all_keys`) and the kinds of
value a user can type (non-finite, tiny and huge numbers, wrong types, empty arrays and tables)
on the built-in cases: every outcome of loading (``load_case(name, {key: value})``), of the size
estimate and, where the estimate says the run is small, of the set-up without stepping (the
solver's construction and its initial state) is a result or a :class:`ConfigError` naming the key.
About 100 configurations in the quick suite (derandomized), 2,000 in the validation tier; a
bounded fuzz of the shipped case files (src/sphale/cases/*.toml, examples/*.toml), one value
mutated at a time, in the validation tier.
"""
from __future__ import annotations

import collections
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings, strategies as st

from conftest import ROOT
from sphale.cases import BUILTIN, get_case_module
from sphale.cases.loading import load_case
from sphale.config.docs import all_keys
from sphale.config.schema import ConfigError

CASES = sorted(BUILTIN)
KEYS = all_keys()

#: the set-up (solver and initial state) runs where the estimate counts at most this many particles
#: (every built-in case at its defaults)
SETUP_MAX = 20000

NAN, INF = float("nan"), float("inf")
#: the values a user can type, by kind (TOML values: --set parses them as TOML)
NUMBERS = [NAN, INF, -INF, 0.0, -0.0, 5e-324, 1e-300, -1e-300, 1e-30, 1e300, -1e300, 1.7976931348623157e308,
           -1.0, 0.5, 1.0, 2.0, 3.0, 1e6, 0, 1, -1, 2, 3, 7, 10**6, 2**31, 2**63 - 1, -(2**63)]
WRONG = [True, False, "", "abc", "none", "1e-3", "box", "rk3", "plane", {}, {"a": 1}, [], [[]], [[1.0, 2.0]],
         ["a", "b"], [True], [{}]]
VECTORS = [[], [0.0], [0.0, 0.0], [1.0, 2.0], [0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [NAN, 0.0], [INF, INF],
           [0.0, -INF, 0.0], [1e300, -1e300], [1e-300, 1e-300, 1e-300], [0.0, 0.0, 0.0, 0.0], [1, 2], ["a", 1.0]]

values = st.one_of(st.sampled_from(NUMBERS), st.sampled_from(WRONG), st.sampled_from(VECTORS),
                   st.floats(allow_nan=True, allow_infinity=True),
                   st.integers(min_value=-(2**63), max_value=2**63 - 1),
                   st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4))
keys = st.one_of(st.sampled_from(KEYS), st.sampled_from([k.replace(".0.", ".1.") for k in KEYS if ".0." in k]))

FACTORS = [0.0, -1.0, 1e-9, 1e-3, 0.1, 0.5, 0.5, 0.9, 0.9, 1.1, 1.1, 2.0, 2.0, 10.0, 1e3, 1e9]


@st.composite
def case_key_value(draw):
    """A case, a key and a value: any value of any kind, or the case's own
    value of the key scaled (two times in three where it has one: a plausible value that gets past validation into the derivations and
    the set-up)."""
    case = draw(st.sampled_from(CASES))
    key = draw(st.one_of(st.sampled_from(sorted(_resolved(case))), keys))  # half the time a key it has
    own = _resolved(case).get(key)
    if isinstance(own, (int, float)) and not isinstance(own, bool) and draw(st.integers(0, 2)) > 0:
        value = own * draw(st.sampled_from(FACTORS))
        value = int(value) if isinstance(own, int) and abs(value) < 2**63 else float(value)
    elif isinstance(own, tuple) and own and all(isinstance(c, (int, float)) for c in own) \
            and draw(st.integers(0, 2)) > 0:
        f = draw(st.sampled_from(FACTORS))
        value = [float(c) * f for c in own]
    else:
        value = draw(values)
    return case, key, value


_RESOLVED = {}


def _resolved(case):
    if case not in _RESOLVED:
        _RESOLVED[case] = load_case(case).flat()
    return _RESOLVED[case]


QUICK = settings(max_examples=100, deadline=None, derandomize=True, database=None,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
VALIDATION = settings(max_examples=2000, deadline=None, database=None, print_blob=True,
                      suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def names_key(err: ConfigError, key: str) -> bool:
    """The error names the key, its table (an array entry such as walls.0, a section [jet]) or the
    key its value made wrong (its own key attribute, named in the message)."""
    text = str(err)
    parts = key.split(".")
    for n in range(len(parts), 0, -1):
        prefix = ".".join(parts[:n])
        if (n >= 2 and prefix in text) or prefix + "." in text:  # the key, its array entry, its table
            return True
    return f"[{parts[0]}]" in text


def setup(cfg) -> None:
    """The size estimate, and where it says the run is small the set-up without stepping."""
    from sphale.estimate import estimate
    from sphale.solver import Solver

    est = estimate(cfg)
    for v in (est.bytes, est.steps, est.wall_s, est.particles):
        assert not math.isnan(v), (v, est)
    if not est.fits() or not est.particles <= SETUP_MAX:
        return "estimated"
    solver = Solver(cfg, get_case_module(cfg.case.template))
    solver.initial_state()
    return "set up"


def outcome(case: str, key: str, value) -> str:
    """'refused' (loading), 'estimated' (too large to set up here), 'set up' or 'refused at set-up';
    any other exception propagates (the test fails on it)."""
    try:
        cfg = load_case(case, {key: value})
    except ConfigError as e:
        assert names_key(e, key), f"{case} --set {key}={value!r}: the error does not name the key: {e}"
        return "refused"
    try:
        return setup(cfg)
    except ConfigError as e:
        assert names_key(e, key) or e.key is not None, f"{case} --set {key}={value!r}: {e}"
        return "refused at set-up"


@QUICK
@given(ckv=case_key_value())
def test_any_value_on_any_key_quick(ckv):
    event(outcome(*ckv))


@pytest.mark.slow
@VALIDATION
@given(ckv=case_key_value())
def test_any_value_on_any_key(ckv):
    event(outcome(*ckv))


# ---------------------------------------------------------------- the shipped case files
SHIPPED = sorted((ROOT / "src" / "sphale" / "cases").glob("*.toml")) + sorted((ROOT / "examples").glob("*.toml"))
MUTATIONS = [NAN, INF, -INF, 0.0, -1.0, 1e-300, 1e300, 0, -1, 2**63 - 1, "abc", "", True, [], [NAN], {}, None]


def leaves(data, prefix=""):
    """(dotted key, value) of a case file's values (arrays of tables indexed: walls.0.start)."""
    for k, v in data.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            yield from leaves(v, key + ".")
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for i, x in enumerate(v):
                yield from leaves(x, f"{key}.{i}.")
        else:
            yield key, v


def mutations(value) -> list:
    """The values tried in place of a case file's ``value``: every kind of MUTATIONS, and the value
    itself scaled (a number, a vector)."""
    out = list(MUTATIONS)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        out += [type(value)(value * f) if isinstance(value, float) else int(value * f) for f in (0.1, 0.5, 2, 10)]
    elif isinstance(value, list) and value and all(isinstance(c, (int, float)) and not isinstance(c, bool)
                                                   for c in value):
        out += [[c * f for c in value] for f in (0.5, 2)] + [value[:-1], value + [0.0]]
    return out


def test_the_shipped_files_are_found():
    assert len(SHIPPED) >= 10 and all(p.is_file() for p in SHIPPED)


@pytest.mark.slow
@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_case_files_one_value_mutated(path: Path):
    with open(path, "rb") as f:
        data = tomllib.load(f)
    here = [(k, v) for k, v in leaves(data) if not k.startswith(("case.name", "case.description"))]
    assert here
    tried = [(key, m) for key, v in here for m in mutations(v)]
    seen = collections.Counter(outcome(str(path), key, m) for key, m in tried)
    print(f"{path.name}: {len(here)} keys, {len(tried)} mutations: {dict(seen)}")
    assert seen["refused"] > 0 and sum(seen.values()) == len(tried)
