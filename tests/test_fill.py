"""The compiled fill of hidden parts (vrr.engine.fill) against independent references: scipy's
exact Euclidean distance transform and NumPy's fancy indexing."""

import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt

from vrr.engine.fill import feature_transform, gather_excess, gather_premultiplied


def _masks():
    rng = np.random.default_rng(7)
    for _ in range(40):
        h, w = (int(v) for v in rng.integers(1, 50, 2))
        yield rng.random((h, w)) < rng.random()
    # a few structured ones: one source, a line of sources, a strided (non-contiguous) view
    one = np.ones((31, 17), bool)
    one[30, 0] = False
    yield one
    line = np.ones((20, 40), bool)
    line[:, 25] = False
    yield line
    yield (rng.random((60, 80)) < 0.9)[5:50:2, 3:70]


@pytest.mark.parametrize("blocked", list(_masks()))
def test_feature_transform_gives_a_nearest_source_at_scipys_exact_distance(blocked):
    rows, cols = feature_transform(blocked)
    if blocked.all():  # no source at all
        assert (rows == -1).all() and (cols == -1).all()
        return
    ir, ic = distance_transform_edt(blocked, return_distances=False, return_indices=True)
    ii, jj = np.indices(blocked.shape)
    exact = (ir - ii) ** 2 + (ic - jj) ** 2
    ours = (rows - ii) ** 2 + (cols - jj) ** 2
    np.testing.assert_array_equal(ours, exact)  # ties may pick another source, at that distance
    assert not blocked[rows, cols].any()         # every source is a source
    sources = ~blocked
    np.testing.assert_array_equal(rows[sources], ii[sources])  # a source is its own
    np.testing.assert_array_equal(cols[sources], jj[sources])


def test_gathers_match_fancy_indexing():
    rng = np.random.default_rng(3)
    image = rng.random((40, 50, 3)).astype(np.float32)
    weight = rng.random((30, 35)).astype(np.float32)
    weight[weight < 0.3] = 0
    blocked = rng.random((20, 25)) < 0.6
    rows, cols = feature_transform(blocked)
    wanted = blocked & (rng.random(blocked.shape) < 0.7)
    image_at, weight_at = (6, 9), (4, 2)  # where the transform's box lies in each
    planes = rng.random((4, 20, 25)).astype(np.float32)
    expect = planes.copy()
    ti, tj = np.nonzero(wanted)
    w = weight[rows[ti, tj] + weight_at[0], cols[ti, tj] + weight_at[1]]
    expect[3, ti, tj] = w
    expect[:3, ti, tj] = image[rows[ti, tj] + image_at[0], cols[ti, tj] + image_at[1]].T * w
    gather_premultiplied(planes, wanted, rows, cols, image, image_at, weight, weight_at)
    np.testing.assert_array_equal(planes, expect)

    excess = np.full((20, 25), 0.25, np.float32)
    own = rng.random((20, 25)).astype(np.float32)
    expect = excess.copy()
    expect[ti, tj] = np.maximum((w > 0).astype(np.float32) - own[ti, tj], 0)
    gather_excess(excess, wanted, rows, cols, weight, weight_at, own)
    np.testing.assert_array_equal(excess, expect)


def test_a_pixel_without_a_source_is_left_or_cleared():
    blocked = np.ones((4, 5), bool)
    rows, cols = feature_transform(blocked)
    planes = np.full((2, 4, 5), 0.5, np.float32)
    gather_premultiplied(planes, blocked, rows, cols, np.ones((4, 5, 1), np.float32), (0, 0),
                         np.ones((4, 5), np.float32), (0, 0))
    assert (planes == 0.5).all()
    excess = np.full((4, 5), 0.5, np.float32)
    gather_excess(excess, blocked, rows, cols, np.ones((4, 5), np.float32), (0, 0),
                  np.full((4, 5), 0.25, np.float32))
    assert (excess == 0).all()
