"""Line styles that tell many runs apart in one axes."""

from __future__ import annotations

import pytest

from pa10_gym.plotting import MAX_RUN_STYLES, marks_along, run_styles


def test_run_styles_are_pairwise_distinct_and_the_count_is_checked():
    assert MAX_RUN_STYLES == 1040
    styles = run_styles(1040)
    assert len({(s["color"], s["marker"], s["linestyle"]) for s in styles}) == 1040
    assert len({s["color"] for s in styles[:20]}) == 20  # the first 20 runs: 20 colours
    assert len({s["marker"] for s in styles[:13]}) == 13  # the first 13: 13 markers
    assert len({(s["color"], s["marker"]) for s in styles[:260]}) == 260  # solid lines up to 260 runs
    assert {s["linestyle"] for s in styles[:260]} == {"-"}
    assert run_styles(5) == styles[:5]
    for bad in (0, 1041, 2.0, True):
        with pytest.raises(ValueError, match=rf"count must be an integer in 1\.\.1040, got {bad!r}"):
            run_styles(bad)


def test_markers_are_spread_and_offset_per_run():
    offsets = set()
    for run in range(8):
        start, every = marks_along(run, 1001)
        assert every == 83 and 0 <= start < every
        offsets.add(start)
    assert len(offsets) == 8  # lines on top of each other show their markers at different points
    assert marks_along(3, 5) == (0, 1)  # a line shorter than the markers wanted marks every point
