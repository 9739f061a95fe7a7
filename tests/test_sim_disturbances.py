"""Disturbance families: inside the bounds, seeded per trajectory, replayable."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nlverify.errors import UsageError
from nlverify.sim.disturbances import FAMILIES, constant, draw, from_cases, parse_family

BOUNDS = np.array([0.5, 2.0, 0.0])
TIMES = np.linspace(0.0, 20.0, 801)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_every_family_stays_inside_the_bounds(family: str) -> None:
    batch = draw(family, 40, BOUNDS, seed=7)
    assert len(batch) == 40 and batch.evaluate(0.3).shape == (40, 3)
    sup = batch.sup_norm(TIMES)
    assert np.all(sup <= BOUNDS * (1 + 1e-12))
    assert np.all(sup[:, 2] == 0.0)  # a zero bound means no disturbance on that channel


@pytest.mark.parametrize("family", list(FAMILIES))
def test_trajectory_k_is_the_same_whatever_batch_computes_it(family: str) -> None:
    whole = draw(family, 12, BOUNDS, seed=3)
    tail = draw(family, 5, BOUNDS, seed=3, start=7)
    for t in (0.0, 1.3, 17.9):
        np.testing.assert_array_equal(whole.evaluate(t)[7:], tail.evaluate(t))
    other = draw(family, 12, BOUNDS, seed=4)
    if FAMILIES[family].random:  # zero and vertex draw the same whatever the seed
        assert not np.allclose(whole.evaluate(1.3), other.evaluate(1.3))


def test_vertices_enumerate_the_box_corners() -> None:
    batch = draw("vertex", 4, np.array([1.0, 3.0]), seed=0)
    corners = {tuple(v) for v in batch.evaluate(5.0)}
    assert corners == {(1.0, 3.0), (-1.0, 3.0), (1.0, -3.0), (-1.0, -3.0)}


def test_closed_forms_of_decaying_and_piecewise() -> None:
    decaying = draw("decaying", 3, np.array([1.0]), seed=1)
    d0 = decaying.evaluate(0.0)
    np.testing.assert_allclose(decaying.evaluate(2.0), d0 * np.exp(-2.0), rtol=1e-14)
    piecewise = draw("piecewise", 2, np.array([1.0]), seed=1, hold=0.5)
    np.testing.assert_array_equal(piecewise.evaluate(0.51), piecewise.evaluate(0.99))
    assert not np.array_equal(piecewise.evaluate(0.49), piecewise.evaluate(0.51))


def test_cases_round_trip_through_json_for_replay() -> None:
    a = draw("noise", 3, BOUNDS, seed=2)
    b = draw("piecewise", 2, BOUNDS, seed=2)
    cases = json.loads(json.dumps([a.case(1), b.case(0), constant(np.ones((1, 3))).case(0)]))
    replay = from_cases(cases)
    assert replay.family == "mixed" and len(replay) == 3
    for t in (0.0, 3.7, 19.0):
        np.testing.assert_allclose(replay.evaluate(t)[0], a.evaluate(t)[1], rtol=1e-14)
        np.testing.assert_allclose(replay.evaluate(t)[1], b.evaluate(t)[0], rtol=1e-14)
        np.testing.assert_array_equal(replay.evaluate(t)[2], np.ones(3))
    same = from_cases([a.case(0), a.case(2)])
    assert same.family == "noise"
    np.testing.assert_allclose(same.evaluate(4.2)[1], a.evaluate(4.2)[2], rtol=1e-14)


def test_bad_family_or_option_is_a_user_error() -> None:
    with pytest.raises(UsageError, match="unknown disturbance family"):
        draw("brownian", 2, BOUNDS, seed=0)
    with pytest.raises(UsageError, match="no option 'hold'"):
        draw("sinusoid", 2, BOUNDS, seed=0, hold=1.0)
    with pytest.raises(UsageError, match="expected FAMILY"):
        parse_family("sinusoid:fmax")
    assert parse_family("piecewise:hold=0.5,scale=0.2") == ("piecewise",
                                                           {"hold": 0.5, "scale": 0.2})
