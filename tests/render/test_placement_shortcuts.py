"""The placement's shortcuts (issue 26: labels cheaper in CPU) pick what the array way picks:
the first free spot checked one by one, a leader's points made in array ops, a request's spots
kept across pictures."""

from __future__ import annotations

import random

import numpy as np

from app.render.placement import (
    FAR_RINGS,
    PROBE,
    Field,
    Request,
    _along,
    _along_array,
    _gaps,
    _spots,
    around,
    union,
)


def random_field(rng: random.Random) -> Field:
    """A 1280x600 field with a few items and labels placed at random."""
    def box() -> tuple[float, float, float, float]:
        left, top = rng.uniform(-40, 1280), rng.uniform(-40, 600)
        return left, top, left + rng.uniform(5, 160), top + rng.uniform(5, 60)

    names = ["ham", "bread slice", "tomato"]
    field = Field((0.0, 0.0, 1280.0, 600.0), [(box(), rng.choice(names))
                                            for _ in range(rng.randint(0, 12))])
    field.taken = [box() for _ in range(rng.randint(0, 60))]
    return field


def test_the_first_free_spot_is_the_first_of_the_free_ranked_ones():
    rng = random.Random(26)
    probed_past = 0
    for _ in range(400):
        field = random_field(rng)
        left, top = rng.uniform(0, 1200), rng.uniform(0, 560)
        targets = tuple((left + k * 30, top, left + k * 30 + 25, top + 20)
                        for k in range(rng.randint(1, 3)))
        request = Request("ham", (rng.randint(20, 120), rng.randint(10, 20)), targets,
                          rng.uniform(10, 40), "item", "ham")
        for far in (False, True):
            ranking = field._ranking(request, far)
            for strict in (False, True):
                ranked = field._free_ranked(ranking, strict)
                assert field._first_free(ranking, strict) == (ranked[0] if ranked else None)
                candidates = field._candidates(ranking, strict)
                probed_past += bool(ranked) and candidates.index(ranked[0]) >= PROBE
    assert probed_past  # the all-at-once way was taken too


def test_a_leaders_points_as_an_array_are_the_same_floats():
    rng = random.Random(15)
    for _ in range(2000):
        line = ((rng.uniform(-99, 1400), rng.uniform(-99, 999)),
                (rng.uniform(-99, 1400), rng.uniform(-99, 999)))
        step = rng.choice([3.0, 6.0])
        assert np.array_equal(np.array(_along(line, step), float), _along_array(line, step))


def test_kept_spots_are_arounds_spots_and_nobody_may_change_them():
    targets = ((100.0, 200.0, 140.0, 230.0), (150.0, 200.0, 190.0, 230.0))
    size, reach = (60, 14), 20.0
    for far in (False, True):
        gaps = ([reach * ring for ring in range(2, FAR_RINGS + 1)] if far
                else _gaps(size[1], reach))
        want = [s for t in [union(targets), *targets] for g in gaps
                for s in around(t, size, g)]
        spots, boxes, inside = _spots(targets, size, reach, False, far, (0, 0, 1280, 600))
        assert spots == want and np.array_equal(boxes, np.array(want))
        assert _spots(targets, size, reach, False, far, (0, 0, 1280, 600))[1] is boxes
        assert not boxes.flags.writeable and not inside.flags.writeable
