"""nav.coverage: close-range coverage gain for choosing object-search stops."""

from __future__ import annotations

import numpy as np
import pytest

from nav.coverage import coverage_gain, search_targets
from nav.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid


def _room() -> OccupancyGrid:
    """10 m x 4 m at 0.1 m: free, walls occupied, a counter (occupied) along the right end."""
    data = np.full((40, 100), FREE, np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = OCCUPIED
    data[10:30, 90:95] = OCCUPIED
    return OccupancyGrid(data, 0.1, (0.0, 0.0))


def _at(grid: OccupancyGrid, gain: np.ndarray, x: float, y: float) -> float:
    r, c = grid.world_to_cell(np.array([x, y]))
    return float(gain[r, c])


def test_targets_are_occupied_cells_and_unknown_cells_next_to_free_ones():
    data = np.full((5, 8), FREE, np.int8)
    data[:, 5:] = UNKNOWN
    data[2, 1] = OCCUPIED
    t = search_targets(OccupancyGrid(data, 0.1, (0.0, 0.0)))
    assert t[2, 1] and t[:, 5].all()  # the obstacle and the unknown edge
    assert not t[:, 6:].any() and not t[0, 0]  # deep unknown and free floor are not


def test_gain_is_highest_near_unseen_surfaces_and_drops_once_scanned_there():
    g = _room()
    gain = coverage_gain(g, np.zeros((0, 2)), range_m=3.0)
    # A cell 2 m from the counter sees the counter and the end walls; one in the middle sees walls only.
    assert _at(g, gain, 7.0, 2.0) > _at(g, gain, 4.0, 2.0) > 0
    # After a scan at (8, 2) the counter is covered: gain there vanishes, the far end keeps its gain.
    after = coverage_gain(g, np.array([[8.0, 2.0]]), range_m=3.0)
    assert _at(g, after, 8.0, 2.0) == 0.0
    assert _at(g, after, 1.5, 2.0) == pytest.approx(_at(g, gain, 1.5, 2.0))
    assert (after <= gain).all()


def test_targets_closer_than_min_range_do_not_count():
    data = np.full((61, 61), FREE, np.int8)
    data[30, 32] = OCCUPIED  # 0.2 m from the centre cell
    g = OccupancyGrid(data, 0.1, (0.0, 0.0))
    assert coverage_gain(g, np.zeros((0, 2)), range_m=2.0, min_range_m=0.5)[30, 30] == 0.0
    assert coverage_gain(g, np.zeros((0, 2)), range_m=2.0, min_range_m=0.1)[30, 30] == 1.0


def test_everything_covered_gives_zero_and_bad_ranges_are_rejected():
    g = _room()
    spots = np.array([[x, 2.0] for x in np.arange(0.5, 10.0, 1.0)])
    assert not coverage_gain(g, spots, range_m=3.0).any()
    with pytest.raises(ValueError, match="min_range_m"):
        coverage_gain(g, spots, range_m=1.0, min_range_m=1.0)
