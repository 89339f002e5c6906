"""The slice plan: centres on multiples of the step, linear weights in diopters, compact storage."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vrr.engine.slicing import DEPTH_ORDERS, MAX_SLICE_SPAN, plan_slices
from vrr.errors import VrrInputError


def dense_weights(plan):
    """{k: H×W weight map} rebuilt from the plan (tests only: small maps)."""
    full = (0, plan.shape[0], 0, plan.shape[1])
    return {sl.index: sl.weight_map(full) for sl in plan.slices}


def test_pixel_on_a_slice_centre_has_weight_one_there():
    plan = plan_slices(np.array([[0.0, 0.375], [-0.25, 0.375]]), step_d=0.125)
    assert [sl.index for sl in plan.slices] == [-2, 0, 3]
    w = dense_weights(plan)
    np.testing.assert_array_equal(w[3], [[0, 1], [0, 1]])
    np.testing.assert_array_equal(w[0], [[1, 0], [0, 0]])
    assert plan.skipped == (-1, 1, 2)
    assert [sl.defocus_d for sl in plan.slices] == [-0.25, 0.0, 0.375]


def test_weights_interpolate_linearly_in_diopters():
    plan = plan_slices(np.array([[0.1, -0.05]]), step_d=0.125)
    w = dense_weights(plan)
    # 0.1 D = 0.8 of the way from slice 0 to slice 1; −0.05 D = 0.4 of the way from 0 to −1.
    np.testing.assert_allclose(w[0][0], [0.2, 0.6], atol=1e-7)
    np.testing.assert_allclose(w[1][0], [0.8, 0.0], atol=1e-7)
    np.testing.assert_allclose(w[-1][0], [0.0, 0.4], atol=1e-7)
    assert plan.slices[0].weight.dtype == np.float32


def test_round_off_next_to_a_centre_snaps_onto_it():
    # 0.3 / 0.1 = 2.9999999999999996 in float64; float32 0.3 is 0.30000001192...
    for values in (np.array([[0.3, 0.7]]), np.array([[0.3, 0.7]], dtype=np.float32)):
        plan = plan_slices(values, step_d=0.1)
        assert [sl.index for sl in plan.slices] == [3, 7]
        assert all(sl.weight.tolist() == [1.0] for sl in plan.slices)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 7), st.integers(1, 7)),
              elements=st.floats(-6, 6, allow_nan=False)),
       st.sampled_from([0.125, 0.25, 0.1, 1 / 3]))
def test_weights_sum_to_one_and_centroid_is_the_defocus(d, step):
    plan = plan_slices(d, step_d=step)
    w = dense_weights(plan)
    total = sum(w.values())
    centroid = sum(k * step * m for k, m in w.items())
    np.testing.assert_allclose(total, 1.0, atol=1e-6)
    np.testing.assert_allclose(centroid, d, atol=1e-6 * max(1.0, np.abs(d).max()))
    # At most two slices per pixel, and they are neighbours.
    count = sum((m > 0).astype(int) for m in w.values())
    assert count.max() <= 2
    for sl in plan.slices:
        r0, r1, c0, c1 = sl.box
        assert sl.pixel_count == sl.weight.size == int((w[sl.index] > 0).sum())
        rows, cols = np.nonzero(w[sl.index])
        assert (r0, r1, c0, c1) == (rows.min(), rows.max() + 1, cols.min(), cols.max() + 1)
        assert np.all(sl.weight > 0) and np.all(sl.weight <= 1)
    ks = [sl.index for sl in plan.slices]
    assert ks == sorted(ks)
    assert set(ks).isdisjoint(plan.skipped)
    assert set(ks) | set(plan.skipped) == set(range(ks[0], ks[-1] + 1))


@pytest.mark.parametrize("shape, low, high, step", [
    ((700, 120), -1.0, 1.0, 0.1),    # two blocks of rows, slices in two 64-slice words
    ((300, 257), -6.0, 6.0, 0.1),    # four words
    ((150, 40), -20.0, 20.0, 0.01),  # a block spans 63 words: boxes widened pixel by pixel
])
def test_counts_and_boxes_are_those_of_the_pixels_over_many_blocks(shape, low, high, step):
    """Blocks of rows (2¹⁶ pixels each), slices beyond one 64-slice word of presence bits, and
    pixels at random depths: every slice's pixel count and box are exactly its pixels'."""
    rng = np.random.default_rng(shape[0])  # seed: any
    d = rng.uniform(low, high, shape)
    d[100:140, 10:30] = high + 7  # a patch far beyond the rest: slices with a gap between
    plan = plan_slices(d, step_d=step)
    assert plan.slices[-1].index - plan.slices[0].index > 64
    for k, w in dense_weights(plan).items():
        sl = next(s for s in plan.slices if s.index == k)
        rows, cols = np.nonzero(w)
        assert sl.pixel_count == rows.size
        assert sl.box == (rows.min(), rows.max() + 1, cols.min(), cols.max() + 1)


def test_storage_is_one_frame_whatever_the_slices_and_boxes_are_cropped():
    """Hundreds of slices over a depth ramp: 6 bytes per pixel in all, not H×W per slice."""
    d = np.broadcast_to(np.linspace(-20, 20, 800), (50, 800))
    plan = plan_slices(d, step_d=0.125)
    assert len(plan.slices) == 321
    assert plan.grid.below.nbytes + plan.grid.frac.nbytes == 6 * d.size
    entries = sum(sl.weight.size for sl in plan.slices)
    assert entries <= 2 * d.size
    assert max(sl.box_shape[1] for sl in plan.slices) <= 6  # each slice a narrow column band
    assert plan.slices[5].weight_map().shape == plan.slices[5].box_shape


def test_weight_map_of_a_smaller_box_drops_the_rest():
    plan = plan_slices(np.array([[0.0, 0.0, 0.0]]))
    (sl,) = plan.slices
    np.testing.assert_array_equal(sl.weight_map((0, 1, 1, 4)), [[1, 1, 0]])
    with pytest.raises(VrrInputError, match="box"):
        sl.weight_map((0, 1, 3, 1))


def test_single_pixel_and_single_slice():
    plan = plan_slices(np.array([[0.5]]))
    assert [(sl.index, sl.pixel_count, sl.box) for sl in plan.slices] == [(4, 1, (0, 1, 0, 1))]
    assert plan.skipped == ()
    assert plan.shape == (1, 1)


def test_far_to_near_orders():
    plan = plan_slices(np.array([[-1.0, 0.0, 2.0]]))
    assert [sl.defocus_d for sl in plan.far_to_near()] == [2.0, 0.0, -1.0]
    assert [sl.defocus_d for sl in plan.far_to_near("ascending")] == [-1.0, 0.0, 2.0]
    assert set(DEPTH_ORDERS) == {"descending", "ascending"}
    with pytest.raises(VrrInputError, match="`depth_order` must be one of 'descending'"):
        plan.far_to_near("nearest")


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_defocus_is_refused(bad):
    d = np.zeros((3, 4))
    d[1, 2] = bad
    with pytest.raises(VrrInputError, match=r"`defocus_d` must be finite.*row 1, column 2"):
        plan_slices(d)


@pytest.mark.parametrize("step", [0, -0.125, np.nan, np.inf, "big"])
def test_bad_step_is_refused(step):
    with pytest.raises(VrrInputError, match="`step_d`"):
        plan_slices(np.zeros((2, 2)), step_d=step)


@pytest.mark.parametrize("shape", [(4,), (2, 3, 1), (0, 3)])
def test_map_must_be_two_dimensional(shape):
    with pytest.raises(VrrInputError, match="`defocus_d` must be a non-empty H×W map"):
        plan_slices(np.zeros(shape))


def test_absurd_range_is_refused():
    # A depth of 1 mm given where metres were meant: −1000 D.
    with pytest.raises(VrrInputError, match="check the depth unit"):
        plan_slices(np.array([[0.0, -MAX_SLICE_SPAN * 0.125]]))


def test_integer_map_is_accepted():
    plan = plan_slices(np.array([[0, 1]]), step_d=0.5)
    assert [sl.index for sl in plan.slices] == [0, 2]
