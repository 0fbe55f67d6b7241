"""Slope limiters: TVD region, oddness, linear-field exactness, sign rules (over the registry)."""
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sphale.reconstruction.limiters import LIMITER_NAMES, LimiterId, limited_slope

LIMITERS = sorted(LIMITER_NAMES.items())
IDS = [name for name, _ in LIMITERS]
NOT_TVD = {"unlimited"}  # every other (and every new) limiter must be TVD
NOT_SECOND_ORDER = {"none"}  # every other limiter must be exact for linear fields
TVD = [x for x in LIMITERS if x[0] not in NOT_TVD]
TVD_IDS = [x[0] for x in TVD]

# slopes over many decades, both signs, zero included
_mag = st.floats(min_value=1e-300, max_value=1e300)
_slope = st.one_of(st.just(0.0), _mag, _mag.map(lambda x: -x))
_moderate = st.floats(-1e6, 1e6, allow_subnormal=False)


def test_ids_and_names_agree():
    assert {m.name.lower(): int(m) for m in LimiterId} == LIMITER_NAMES


@pytest.mark.parametrize("name,lim_id", LIMITERS, ids=IDS)
@settings(max_examples=300, deadline=None)
@given(s=_slope, d=_slope)
def test_odd_exactly(name, lim_id, s, d):
    a = limited_slope(lim_id, s, d)
    b = limited_slope(lim_id, -s, -d)
    assert math.isfinite(a)
    assert b == -a


@pytest.mark.parametrize("name,lim_id", TVD, ids=TVD_IDS)
@settings(max_examples=300, deadline=None)
@given(s=_slope, d=_slope)
def test_tvd_region(name, lim_id, s, d):
    # psi(r) = lim / d with r = s / d:  0 <= psi <= min(2 r, 2), i.e. |lim| <= 2 min(|s|, |d|)
    lim = limited_slope(lim_id, s, d)
    if (s > 0.0) != (d > 0.0) or s == 0.0 or d == 0.0:
        assert lim == 0.0
        return
    assert lim == 0.0 or math.copysign(1.0, lim) == math.copysign(1.0, d)  # psi >= 0
    bound = 2.0 * min(abs(s), abs(d))
    assert abs(lim) <= bound * (1.0 + 4e-16)


@pytest.mark.parametrize("name,lim_id", TVD, ids=TVD_IDS)
@settings(max_examples=200, deadline=None)
@given(r=st.floats(1e-6, 1e6), d=st.floats(1e-3, 1e3))
def test_tvd_region_in_r(name, lim_id, r, d):
    psi = limited_slope(lim_id, r * d, d) / d
    assert -1e-15 <= psi <= min(2.0 * r, 2.0) * (1.0 + 1e-14)


@pytest.mark.parametrize("name,lim_id", [x for x in LIMITERS if x[0] not in NOT_SECOND_ORDER],
                         ids=[n for n in IDS if n not in NOT_SECOND_ORDER])
@given(d=_slope)
def test_linear_field_exact(name, lim_id, d):
    # linear field: gradient slope equals the pair difference, psi(1) = 1 exactly
    assert limited_slope(lim_id, d, d) == d


@pytest.mark.parametrize("name,lim_id", TVD, ids=TVD_IDS)
@given(s=_moderate, d=_moderate)
def test_sign_rules(name, lim_id, s, d):
    lim = limited_slope(lim_id, s, d)
    if (s > 0.0) != (d > 0.0) or s == 0.0 or d == 0.0:
        assert lim == 0.0  # extremum: first order
    elif name in NOT_SECOND_ORDER:
        assert lim == 0.0
    else:
        assert lim != 0.0 and math.copysign(1.0, lim) == math.copysign(1.0, d)


@pytest.mark.parametrize(
    "name,s,d,expected",
    [
        ("minmod", 1.0, 3.0, 1.0),
        ("minmod", -3.0, -1.0, -1.0),
        ("vanleer", 1.0, 3.0, 1.5),  # 2 s d / (s + d)
        ("vanleer", 3.0, 1.0, 1.5),
        ("vanalbada", 1.0, 3.0, 1.2),  # s d (s + d) / (s^2 + d^2) = 12 / 10
        ("vanalbada", 3.0, 1.0, 1.2),
        ("none", 1.0, 3.0, 0.0),
        ("unlimited", 1.0, 3.0, 1.0),
        ("unlimited", -1.0, 3.0, -1.0),
    ],
)
def test_known_values(name, s, d, expected):
    assert limited_slope(LIMITER_NAMES[name], s, d) == pytest.approx(expected, rel=1e-15)


def test_ordering_of_limiters():
    # classical ordering of compressiveness for r in (0, 1): minmod <= van Albada <= van Leer
    for r in (0.1, 0.3, 0.5, 0.9):
        mm, va, vl = (limited_slope(LIMITER_NAMES[n], r, 1.0) for n in ("minmod", "vanalbada", "vanleer"))
        assert mm <= va <= vl
