"""FFT blur of slices and their occlusion-aware compositing: physics tests with simple kernels."""

import numpy as np
import pytest
import scipy.fft
import scipy.signal

import vrr.engine.blur as vblur
from vrr.engine.blur import (
    SpectrumCache,
    crop_kernel,
    fft_convolve,
    padded_shape,
    window,
)
from vrr.engine.composite import render_slices
from vrr.engine.slicing import plan_slices
from vrr.errors import VrrInputError

# --- kernels and references made here, sum 1 ------------------------------------------------------


def disc(radius: int) -> np.ndarray:
    """Uniform disc: pixel centres within ``radius`` px of the centre."""
    y, x = np.mgrid[-radius:radius + 1, -radius:radius + 1]
    k = (x * x + y * y <= radius * radius + 1e-9).astype(float)
    return k / k.sum()


def gaussian(sigma: float) -> np.ndarray:
    """Gaussian of ``sigma`` px, cut at 3.5 σ."""
    r = max(1, int(np.ceil(3.5 * sigma)))
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    k = np.exp(-(x * x + y * y) / (2 * sigma * sigma))
    return k / k.sum()


IDENTITY = np.ones((1, 1))


def edge_blur(plane: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """The outside reference: convolution of the edge-padded plane, cropped back."""
    r = kernel.shape[0] // 2
    if r == 0:
        return plane * kernel[0, 0]
    padded = np.pad(np.asarray(plane, float), r, mode="edge")
    return scipy.signal.fftconvolve(padded, kernel, mode="same")[r:-r, r:-r]


def blur_for(defocus_d, channel=None, *, px_per_d=4.0):
    """A Gaussian whose σ grows with |ΔD| (and a little per channel); identity in focus."""
    if defocus_d == 0:
        return IDENTITY
    sigma = px_per_d * abs(defocus_d) * (1.0 + 0.15 * (channel or 0))
    return gaussian(sigma)


class Counting:
    """A kernel callback that records its calls."""

    def __init__(self, fn=blur_for):
        self.fn = fn
        self.calls = []

    def __call__(self, defocus_d, channel):
        self.calls.append((defocus_d, channel))
        return self.fn(defocus_d, channel)


def planes(shape) -> int:
    """Planes in an image or stack of that shape."""
    return int(np.prod(shape[:-2], dtype=int))


@pytest.fixture
def fft_calls(monkeypatch):
    """Counts forward real FFTs of image data (kernel spectra excluded)."""
    calls = []
    original = vblur.image_spectrum

    def counting(image, shape, **kw):
        calls.append((np.shape(image), tuple(shape)))
        return original(image, shape, **kw)

    monkeypatch.setattr(vblur, "image_spectrum", counting)
    return calls


# --- vrr.engine.blur
# -------------------------------------------------------------------------------------


def test_fft_convolve_with_edge_border_matches_edge_padded_convolution():
    rng = np.random.default_rng(7)  # seed: any; random image and kernel
    image = rng.random((37, 53)).astype(np.float32)
    kernel = rng.random((11, 11))
    kernel /= kernel.sum()
    out = fft_convolve(image, kernel, border="edge")
    assert out.dtype == np.float32 and out.shape == image.shape
    np.testing.assert_allclose(out, edge_blur(image, kernel), atol=1e-5, rtol=0)


def test_fft_convolve_on_a_stack_convolves_each_plane():
    rng = np.random.default_rng(3)
    stack = rng.random((2, 3, 20, 24)).astype(np.float32)
    kernel = gaussian(1.5)
    out = fft_convolve(stack, kernel, border="edge", workers=2)
    assert out.shape == stack.shape
    for i in range(2):
        for j in range(3):
            np.testing.assert_allclose(out[i, j], edge_blur(stack[i, j], kernel), atol=1e-5)


@pytest.mark.parametrize("start, shape", [((0, 0), (30, 40)), ((-5, -5), (40, 50)),
                                          ((-3, 7), (12, 45)), ((25, 35), (10, 10)),
                                          ((4, -5), (3, 2))])
def test_fft_convolve_windows_are_linear_convolution(start, shape):
    """Any output window, spilling past the crop or not, equals the zero-padded convolution."""
    rng = np.random.default_rng(11)
    image = rng.random((30, 40)).astype(np.float32)
    kernel = disc(5)
    out = fft_convolve(image, kernel, out_start=start, out_shape=shape)
    big = np.zeros((130, 140))
    big[50:80, 50:90] = image
    ref = scipy.signal.fftconvolve(big, kernel, mode="same")
    r0, c0 = 50 + start[0], 50 + start[1]
    np.testing.assert_allclose(out, ref[r0:r0 + shape[0], c0:c0 + shape[1]], atol=1e-5)


def test_no_wrap_around():
    """An impulse in one corner puts nothing in the opposite corner (circular FFT would)."""
    image = np.zeros((16, 16), np.float32)
    image[0, 0] = 1.0
    out = fft_convolve(image, np.full((9, 9), 1 / 81), out_start=(-4, -4), out_shape=(24, 24))
    assert abs(out[4:9, 4:9].sum() - 25 / 81) < 1e-6
    assert np.abs(out[12:, 12:]).max() < 1e-7


def test_padded_shape_is_just_enough_and_fast():
    # "same": n + r; full linear: n + 2r; both rounded up to a fast length.
    assert padded_shape((100, 100), 10) == (scipy.fft.next_fast_len(110, real=True),) * 2
    full = padded_shape((100, 100), 10, out_start=(-10, -10), out_shape=(120, 120))
    assert full == (scipy.fft.next_fast_len(120, real=True),) * 2
    assert padded_shape((97, 1), 0) == (scipy.fft.next_fast_len(97, real=True), 1)


def test_one_pixel_kernel_is_a_scaling_without_fft(fft_calls):
    image = np.arange(12.0).reshape(3, 4)
    out = fft_convolve(image, [[0.5]], out_start=(-1, 0), out_shape=(4, 4))
    np.testing.assert_array_equal(out, np.vstack([np.zeros((1, 4)), image * 0.5]))
    np.testing.assert_array_equal(fft_convolve(image, [[1.0]], border="edge"), image)
    assert fft_calls == []


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_fft_convolve_refuses_non_finite(bad):
    image = np.zeros((4, 4))
    image[1, 1] = bad
    with pytest.raises(VrrInputError, match="`image` must be finite"):
        fft_convolve(image, disc(1))
    with pytest.raises(VrrInputError, match="`kernel` must be finite"):
        fft_convolve(np.zeros((4, 4)), np.full((3, 3), bad))


def test_fft_convolve_refuses_bad_arguments():
    with pytest.raises(VrrInputError, match="odd square"):
        fft_convolve(np.zeros((4, 4)), np.ones((2, 2)))
    with pytest.raises(VrrInputError, match="`border` must be one of 'zero', 'edge'"):
        fft_convolve(np.zeros((4, 4)), disc(1), border="wrap")
    with pytest.raises(VrrInputError, match="`image` must be a real array"):
        fft_convolve(np.zeros(4), disc(1))


def test_window_is_zero_outside():
    np.testing.assert_array_equal(window(np.ones((2, 2)), (-1, 1), (3, 3)),
                                  [[0, 0, 0], [1, 0, 0], [1, 0, 0]])


@pytest.mark.parametrize("n, shape", [(1, (4, 6)), (3, (5, 7)), (7, (7, 9)), (17, (40, 64))])
def test_kernel_spectrum_is_the_rfft2_of_the_kernel_centred_on_the_origin(n, shape):
    rng = np.random.default_rng(n)
    kernels = rng.random((2, n, n)).astype(np.float32)
    for k, spec in zip(kernels, vblur.kernel_spectrum(kernels, shape), strict=True):
        grid = np.zeros(shape)
        grid[:n, :n] = k
        expected = np.fft.rfft2(np.roll(grid, (-(n // 2), -(n // 2)), axis=(0, 1)))
        np.testing.assert_allclose(spec, expected, atol=2e-6 * n * n)


def test_a_kernel_wider_than_a_small_slice_and_its_clipped_window_still_blurs_it():
    """A 4×4 patch in a 30×30 frame blurred by a 41×41 disc: the slice's blur window is cut by
    the frame on both sides, and its FFT grid must still hold the kernel (it was refused)."""
    d = np.full((30, 30), 1.0)
    d[13:17, 13:17] = 0.0
    kernels = {0.0: disc(20), 1.0: IDENTITY}
    white = render_slices(np.ones((30, 30, 1), np.float32), d, lambda dd, c: kernels[dd],
                          shared_kernel=True)
    np.testing.assert_array_equal(white, 1.0)  # a uniform scene stays uniform
    rng = np.random.default_rng(2)  # seed: any
    rgb = rng.random((30, 30, 1)).astype(np.float32)
    out = render_slices(rgb, d, lambda dd, c: kernels[dd], shared_kernel=True)
    assert rgb.min() <= out.min() and out.max() <= rgb.max()
    assert min(vblur.padded_shape((4, 4), 20, out_start=(-13, -13), out_shape=(30, 30))) >= 41


def test_image_placed_in_the_grid_reads_its_spill_without_wrapping():
    # The image at grid index `at`: the blur window that starts above and left of the image is
    # read at out_start + at, a view of the grid, and equals the window read with wrap-around.
    rng = np.random.default_rng(3)  # seed: any
    image = rng.random((2, 20, 30)).astype(np.float32)
    kernel = rng.random((7, 7)).astype(np.float32)
    start, out_shape = (-3, -3), (26, 36)
    shape = vblur.padded_shape(image.shape, 3, out_start=start, out_shape=out_shape)
    kspec = vblur.kernel_spectrum(kernel, shape)
    wrapped = vblur.spectrum_to_image(vblur.image_spectrum(image, shape) * kspec, shape,
                                         out_start=start, out_shape=out_shape)
    placed = vblur.spectrum_to_image(vblur.image_spectrum(image, shape, at=(3, 3)) * kspec,
                                        shape, out_start=(0, 0), out_shape=out_shape)
    assert placed.base is not None  # a view of the transform's grid, not a copy
    np.testing.assert_allclose(placed, wrapped, atol=1e-5, rtol=0)
    with pytest.raises(VrrInputError, match="outside the FFT grid"):
        vblur.image_spectrum(image, shape, at=(shape[0] - 10, 0))


def test_spectrum_cache_is_keyed_by_content_and_grid():
    cache = SpectrumCache()
    k = gaussian(2.0)
    a = cache.spectrum(k, (64, 64))
    b = cache.spectrum(k.copy(), (64, 64))  # another array, same kernel: a hit
    assert a is b and (cache.hits, cache.misses) == (1, 1)
    cache.spectrum(k, (64, 80))
    cache.spectrum(gaussian(2.5), (64, 64))
    assert (cache.hits, cache.misses, len(cache)) == (1, 3, 3)
    small = SpectrumCache(max_bytes=a.nbytes)
    small.spectrum(k, (64, 64))
    small.spectrum(gaussian(2.5), (64, 64))
    assert len(small) == 1


def test_crop_kernel_keeps_the_energy_asked_for():
    k = gaussian(3.0)  # 23×23
    cropped = crop_kernel(k, energy=0.99)
    n = cropped.shape[0]
    r, c = k.shape[0] // 2, n // 2
    kept = k[r - c:r + c + 1, r - c:r + c + 1].sum()
    smaller = k[r - c + 1:r + c, r - c + 1:r + c].sum()
    assert n % 2 == 1 and kept >= 0.99 > smaller
    assert cropped.dtype == np.float32 and abs(float(cropped.sum()) - 1) < 1e-6
    np.testing.assert_allclose(cropped, k[r - c:r + c + 1, r - c:r + c + 1] / kept, rtol=1e-5)
    assert crop_kernel(k, energy=1.0).shape == k.shape
    assert crop_kernel(np.pad(disc(2), 4), energy=1.0).shape == (5, 5)  # exact-zero rim goes


def test_crop_kernel_of_a_near_delta_is_one_pixel():
    k = np.zeros((7, 7))
    k[3, 3] = 0.9995
    k[2, 3] = 0.0005
    np.testing.assert_array_equal(crop_kernel(k, energy=0.999), [[1.0]])


def test_crop_kernel_refuses_bad_kernels_and_fractions():
    with pytest.raises(VrrInputError, match="non-negative"):
        crop_kernel(np.array([[0, -0.2, 0], [0, 1.2, 0], [0, 0, 0]]))
    rounded = disc(1)
    rounded[0, 0] = -1e-9  # an FFT PSF's round-off is accepted
    assert crop_kernel(rounded, energy=1.0).min() >= 0
    for energy in (0, 1.5, np.nan):
        with pytest.raises(VrrInputError, match="`crop_energy`"):
            crop_kernel(disc(1), energy=energy)


# --- render_slices: one plane ---------------------------------------------------------------------


@pytest.mark.parametrize("shared", [True, False])
def test_a_plane_is_its_kernel_convolved_with_edge_padding(shared):
    rng = np.random.default_rng(5)
    rgb = rng.random((40, 56, 3)).astype(np.float32)
    defocus = np.full((40, 56), 0.375)  # an exact multiple of 1/8 D: one slice
    out = render_slices(rgb, defocus, blur_for, shared_kernel=shared, crop_energy=1.0)
    assert out.dtype == np.float32 and out.shape == rgb.shape
    for c in range(3):
        ref = edge_blur(rgb[..., c], blur_for(0.375, None if shared else c))
        np.testing.assert_allclose(out[..., c], ref, atol=1e-5, rtol=0)


def test_a_plane_uses_the_cropped_renormalised_kernel():
    rng = np.random.default_rng(6)
    rgb = rng.random((30, 30, 1)).astype(np.float32)
    defocus = np.full((30, 30), -0.5)
    out = render_slices(rgb, defocus, blur_for, shared_kernel=True, crop_energy=0.99)
    cropped = crop_kernel(blur_for(-0.5), energy=0.99)
    assert cropped.shape[0] < blur_for(-0.5).shape[0]
    np.testing.assert_allclose(out[..., 0], edge_blur(rgb[..., 0], cropped), atol=1e-5)


def test_kernel_wider_than_the_frame():
    rgb = np.zeros((6, 9, 1), np.float32)
    rgb[2, 3] = 1.0
    out = render_slices(rgb, np.ones((6, 9)), lambda d, c: disc(12), shared_kernel=True,
                        crop_energy=1.0)
    np.testing.assert_allclose(out[..., 0], edge_blur(rgb[..., 0], disc(12)), atol=1e-6)


# --- render_slices: energy, occlusion, seams ------------------------------------------------------


@pytest.mark.parametrize("shared", [True, False])
def test_uniform_scene_stays_uniform_over_random_depths(shared):
    rng = np.random.default_rng(2)  # random defocus per pixel, to the frame's edges
    defocus = rng.uniform(-1.0, 1.2, (48, 64))
    defocus[:, :16] = 0.8  # and a region on one slice touching three edges
    white = np.ones((48, 64, 3), np.float32)
    out = render_slices(white, defocus, blur_for, step_d=0.125, shared_kernel=shared)
    np.testing.assert_allclose(out, 1.0, atol=1e-5, rtol=0)
    grey = np.broadcast_to(np.float32([0.2, 0.5, 4.0]), (48, 64, 3))  # HDR value kept
    out = render_slices(grey, defocus, blur_for, shared_kernel=shared)
    np.testing.assert_allclose(out, grey, rtol=1e-5)


def bar_scene(height=40, width=80, cols=(35, 45)):
    mask = np.zeros((height, width))
    mask[:, cols[0]:cols[1]] = 1.0
    return mask


def test_in_focus_black_bar_before_blurred_white_background_has_no_halo():
    mask = bar_scene()
    rgb = np.repeat((1 - mask)[..., None], 3, axis=2).astype(np.float32)
    rgb[:3, :3] = 4.0  # a bright patch far from the bar, so the output range is not [0, 1]
    defocus = np.where(mask > 0, 0.0, 1.0)  # background farther: larger ΔD
    out = render_slices(rgb, defocus, lambda d, c: disc(6) if d else IDENTITY, shared_kernel=True)
    bar = mask > 0
    assert np.all(out[bar] == 0.0)                          # exactly black
    assert out[:, 20:].max() <= 1.0 + 1e-6                  # no bright halo
    np.testing.assert_allclose(out[:, [33, 34, 45, 46]], 1.0, atol=1e-4)  # no dark halo beside it
    np.testing.assert_allclose(out[:, 20:][~bar[:, 20:]], 1.0, atol=1e-4)


def test_in_focus_black_bar_before_blurred_texture_stays_within_the_texture():
    rng = np.random.default_rng(4)
    texture = rng.uniform(0.2, 0.9, (40, 80, 3)).astype(np.float32)
    mask = bar_scene()
    rgb = texture * (1 - mask)[..., None].astype(np.float32)
    rgb[:2, :2] = 3.0  # far from the bar: the output range is wider than the texture's
    defocus = np.where(mask > 0, 0.0, 1.0)
    out = render_slices(rgb, defocus, lambda d, c: gaussian(2.0) if d else IDENTITY)
    assert np.all(out[mask > 0] == 0.0)
    near = out[:, 20:][mask[:, 20:] == 0]
    assert near.max() <= texture.max() + 1e-6 and near.min() >= texture.min() - 1e-6


@pytest.mark.parametrize("shape, sigma_per_d, budget", [
    ((1500, 200), 4.5, None),     # two strips of the default size
    ((120, 120), 2.0, 260_000),   # a budget that cuts the slices into strips thinner than 2 radii
])
def test_opaque_blurred_occluder_hides_a_bright_background_across_strip_seams(
        shape, sigma_per_d, budget):
    """Coverage that sums to 1 over overlapping strips must be exactly 1: behind an opaque
    occluder an HDR background (10⁴ × the occluder) must not leak through, even by a step."""
    h, w = shape
    m = 30 if budget is None else 12
    d = np.full(shape, 0.25)
    d[m:-m, m:-m] = -2.0  # the occluder, nearer (descending order: smaller ΔD is nearer)
    rgb = np.full(shape + (1,), 1e4, np.float32)
    rgb[m:-m, m:-m] = 1.0
    lines = []
    out = render_slices(rgb, d, lambda dd, c: gaussian(sigma_per_d * abs(dd)) if dd else IDENTITY,
                        shared_kernel=True, max_memory_bytes=budget, explain=lines.append)
    assert any(" strips of " in line for line in lines)  # the slices are cut into strips
    inner = out[m + 30:-m - 30, m + 30:-m - 30, 0] if budget is None else out[40:-40, 40:-40, 0]
    np.testing.assert_array_equal(inner, 1.0)


def test_occluder_coverage_is_kept_to_its_16_bit_step():
    """Occluder coverage is stored in steps of 1/65535: the image seen past a blurred occluder
    is within that (and float32 round-off) of the exact value, and a full occluder hides all."""
    mask = bar_scene()
    rgb = np.repeat((1 - mask)[..., None], 3, axis=2).astype(np.float32)
    defocus = np.where(mask > 0, -1.0, 0.0)
    out = render_slices(rgb, defocus, lambda d, c: disc(6) if d else IDENTITY,
                        shared_kernel=True, crop_energy=1.0)
    expected = 1 - edge_blur(mask, disc(6))
    assert np.abs(out[..., 0] - expected).max() < 0.5 / 65535 + 2e-6  # half a step


@pytest.mark.parametrize("bar_d", [-1.0, -1.0 + 1e-7])
def test_blurred_black_bar_before_in_focus_white_is_one_minus_blurred_mask(bar_d):
    """Also with the bar a hair off its slice: the farther slice's 10⁻⁶ share and its different
    kernel must not change how the bar occludes."""
    mask = bar_scene()
    rgb = np.repeat((1 - mask)[..., None], 3, axis=2).astype(np.float32)
    defocus = np.where(mask > 0, bar_d, 0.0)  # bar nearer: smaller ΔD
    kernels = {-1.0: disc(6), -0.875: disc(4), 0.0: IDENTITY}
    out = render_slices(rgb, defocus, lambda d, c: kernels[d], shared_kernel=True)
    expected = 1 - edge_blur(mask, disc(6))
    for c in range(3):
        np.testing.assert_allclose(out[..., c], expected, atol=1e-4, rtol=0)


def test_middle_layer_continues_behind_a_blurred_occluder():
    """Far white wall, in-focus grey board, blurred black bar inside the board: the board shows."""
    rgb = np.ones((50, 90, 1), np.float32)
    defocus = np.full((50, 90), 1.0)
    rgb[:, :60], defocus[:, :60] = 0.5, 0.0
    bar = np.zeros((50, 90))
    bar[10:40, 25:35] = 1.0
    rgb[bar > 0], defocus[bar > 0] = 0.0, -1.0
    kernel = {-1.0: disc(5), 0.0: IDENTITY, 1.0: disc(3)}
    out = render_slices(rgb, defocus, lambda d, c: kernel[d], shared_kernel=True)
    expected = 0.5 * (1 - edge_blur(bar, disc(5)))
    np.testing.assert_allclose(out[:, :50, 0], expected[:, :50], atol=1e-5)


def test_blurred_bump_on_an_in_focus_surface_opens_no_seam_to_the_background():
    """A black surface (0 D) with a slightly nearer, blurred bump (−0.25 D, within the gap) and a
    white background (+1 D) close by: the surface is opaque as a whole, no white line appears."""
    rgb = np.zeros((60, 120, 1), np.float32)
    defocus = np.zeros((60, 120))
    rgb[:, 80:], defocus[:, 80:] = 1.0, 1.0
    defocus[20:40, 55:70] = -0.25
    out = render_slices(rgb, defocus, lambda d, c: gaussian(0.3 + 5 * abs(d)) if d else IDENTITY)
    assert np.abs(out[:, :80]).max() < 1e-5
    np.testing.assert_allclose(out[:, 80:], 1.0, atol=1e-5)


def smooth_texture(shape, rng):
    y, x = np.mgrid[0:shape[0], 0:shape[1]]
    waves = [np.sin(rng.uniform(0, 0.15) * x + rng.uniform(0, 0.15) * y + rng.uniform(0, 6.3))
             for _ in range(9)]
    return (0.5 + np.stack([sum(waves[3 * c:3 * c + 3]) for c in range(3)], -1) / 8).astype(
        np.float32)


def test_a_nearest_pixel_transform_shared_between_slices_changes_nothing(monkeypatch):
    """The continuation of slice m behind nearer slices within the gap and the fill of slice
    m + 2's hidden parts seek the nearest pixel at farness ≥ m: over frame-filling slices one
    transform serves both. The render equals one that makes each anew (a memory budget turns
    the sharing off), and makes fewer transforms."""
    import vrr.engine.composite as composite

    calls = []
    edt = composite.distance_transform_edt

    def counted(*args, **kwargs):
        calls.append(1)
        return edt(*args, **kwargs)

    monkeypatch.setattr(composite, "distance_transform_edt", counted)
    rng = np.random.default_rng(5)  # squares of 6 px at 7 slices 1/8 D apart, all frame-filling
    levels = np.kron(rng.integers(0, 7, (8, 8)), np.ones((6, 6), int))
    defocus = (levels - 3) * 0.125
    rgb = smooth_texture(levels.shape, rng)

    def kernel(d, c):
        return gaussian(0.6 + abs(d) * 4)

    shared = render_slices(rgb, defocus, kernel)
    made_shared, calls[:] = len(calls), []
    anew = render_slices(rgb, defocus, kernel, max_memory_bytes=10**12)
    np.testing.assert_array_equal(shared, anew)
    assert made_shared < len(calls)


def test_cropped_boxes_give_the_frame_sized_result(monkeypatch):
    """Working boxes are only an economy: growing every box to the frame changes nothing.

    Scenes are layered like real ones (a far background, nearer rectangles drawn over farther
    ones). Where a slice shows only through a hole in a nearer surface, frame-sized boxes would
    continue it from its pixels far away and the boxes, rightly, do not: such scenes differ.
    """
    rng = np.random.default_rng(21)  # random rectangles at random depths over a smooth texture
    cases = []
    for _ in range(6):
        shape = tuple(rng.integers(30, 90, 2))
        defocus = np.full(shape, 3.0)
        for depth in np.sort(rng.uniform(-2, 2.5, 4))[::-1]:
            r, c = rng.integers(0, shape[0]), rng.integers(0, shape[1])
            h, w = rng.integers(3, 30, 2)
            defocus[r:r + h, c:c + w] = depth
        cases.append((smooth_texture(shape, rng), defocus))

    def kernel(d, c):
        return disc(int(min(12, abs(d) * 5)))

    for rgb, d in cases:
        np.testing.assert_allclose(render_slices(rgb, d, kernel),
                                   render_slices(rgb, d, kernel, boxes="frame"), atol=1e-5)


def test_split_pixels_composite_to_their_colour_with_identity_kernels():
    """0.3 of each pixel on the far slice, 0.7 on the near one: exactly the surface's colour."""
    rng = np.random.default_rng(8)
    rgb = rng.random((16, 20, 3)).astype(np.float32)
    defocus = np.full((16, 20), 0.0375)  # 0.3 of the way from 0 to 1/8 D; 1/8 D is farther
    plan = plan_slices(defocus)
    assert [(sl.index, round(float(sl.weight[0]), 6)) for sl in plan.slices] == [(0, 0.7),
                                                                                  (1, 0.3)]
    out = render_slices(rgb, defocus, lambda d, c: IDENTITY)
    np.testing.assert_allclose(out, rgb, atol=1e-6)
    out = render_slices(rgb, rng.uniform(-2, 2, (16, 20)), lambda d, c: IDENTITY)
    np.testing.assert_allclose(out, rgb, atol=1e-6)  # any depths: identity kernels change nothing


def scatter_reference(texture_1d, defocus_1d, sigma_of):
    """Each pixel spread by its own Gaussian and normalised: a continuous surface's image."""
    width, pad = texture_1d.size, 80
    colour = np.pad(texture_1d, pad, mode="edge")
    sigma = sigma_of(np.pad(defocus_1d, pad, mode="edge"))[None, :]
    x = np.arange(width)[:, None]
    p = np.arange(-pad, width + pad)[None, :]
    g = np.exp(-(x - p) ** 2 / (2 * sigma * sigma)) / sigma
    return (g * colour).sum(1) / g.sum(1)


@pytest.mark.parametrize("axis", [0, 1])
def test_depth_ramp_of_a_uniform_surface_stays_uniform(axis):
    defocus = np.linspace(-1.5, 1.5, 96)
    defocus = np.broadcast_to(defocus[:, None] if axis == 0 else defocus[None, :], (96, 96))
    rgb = np.broadcast_to(np.float32([0.3, 0.6, 0.9]), (96, 96, 3))
    out = render_slices(rgb, defocus, blur_for)
    np.testing.assert_allclose(out, rgb, atol=1e-5)


def test_depth_ramp_of_a_texture_has_no_seams():
    """Texture and depth both vary across columns: slices are column bands.

    A spatially varying blur may itself step more than the texture where the blur crosses focus,
    so the steps are compared with those of the continuous surface's image (normalised scatter).
    """
    x = np.arange(160)
    texture = 0.5 + 0.4 * np.sin(2 * np.pi * x / 23.0)
    defocus = np.linspace(-1.5, 1.5, 160)

    def sigma_of(d):
        return 0.3 + 5.0 * np.abs(d)

    rgb = np.broadcast_to(texture[None, :, None], (8, 160, 1)).astype(np.float32)
    out = render_slices(rgb, np.broadcast_to(defocus, (8, 160)),
                        lambda d, c: gaussian(sigma_of(d)), shared_kernel=True)[4, :, 0]
    reference = scatter_reference(texture, defocus, sigma_of)
    assert np.abs(np.diff(out) - np.diff(reference))[10:-10].max() < 0.005
    np.testing.assert_allclose(out[10:-10], reference[10:-10], atol=0.02)


def test_depth_ramp_across_rows_changes_contrast_smoothly():
    """Texture across columns, depth across rows: each row's contrast follows its blur smoothly."""
    x = np.arange(128)
    texture = 0.5 + 0.4 * np.sin(2 * np.pi * x / 23.0)
    rgb = np.broadcast_to(texture[None, :, None], (96, 128, 1)).astype(np.float32)
    defocus = np.broadcast_to(np.linspace(-1.5, 1.5, 96)[:, None], (96, 128))
    out = render_slices(rgb, defocus, lambda d, c: gaussian(0.3 + 2.5 * abs(d)),
                        shared_kernel=True)[..., 0]
    contrast = (out[:, 20:-20].max(1) - out[:, 20:-20].min(1)) / 2
    assert np.abs(np.diff(contrast, 2)[4:-4]).max() < 2e-3  # no step at slice boundaries
    assert np.abs(np.diff(out, axis=1)).max() <= np.abs(np.diff(texture)).max()


def test_layers_blurred_side_by_side_give_the_sequential_result_exactly():
    """Layers are blurred on several cores and composited in order: the same numbers as one core."""
    rng = np.random.default_rng(31)
    defocus = np.full((70, 90), 2.0)
    for depth in (1.5, 0.5, -0.25, -1.0):
        r, c = rng.integers(0, 50, 2)
        defocus[r:r + 25, c:c + 30] = depth
    rgb = smooth_texture((70, 90), rng)

    def kernel(d, c):
        return gaussian(0.4 + 2 * abs(d) * (1 + 0.2 * c))

    one = render_slices(rgb, defocus, kernel, workers=None)
    np.testing.assert_array_equal(render_slices(rgb, defocus, kernel, workers=-1), one)
    np.testing.assert_array_equal(render_slices(rgb, defocus, kernel, workers=2), one)


def test_depth_order_ascending_mirrors_descending():
    rng = np.random.default_rng(9)
    rgb = rng.random((24, 30, 3)).astype(np.float32)
    defocus = rng.choice([-0.5, 0.0, 0.25, 1.0], size=(24, 30))
    out = render_slices(rgb, defocus, blur_for)
    mirrored = render_slices(rgb, -defocus, lambda d, c: blur_for(-d, c), depth_order="ascending")
    np.testing.assert_allclose(mirrored, out, atol=1e-6)


# --- render_slices: robustness, calls, reporting -------------------------------------------------


def test_output_is_finite_for_hdr_and_extreme_depths():
    rng = np.random.default_rng(10)
    rgb = (rng.random((32, 32, 3)) ** 8 * 1e4).astype(np.float32)
    defocus = rng.choice([-3.0, -0.01, 0.0, 0.07, 2.5], size=(32, 32))
    out = render_slices(rgb, defocus, lambda d, c: disc(min(15, int(abs(d) * 6))))
    assert np.all(np.isfinite(out)) and out.min() >= 0 and out.max() <= rgb.max() * (1 + 1e-5)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_inputs_are_refused(bad):
    rgb = np.zeros((4, 4, 3), np.float32)
    rgb[1, 2, 0] = bad
    with pytest.raises(VrrInputError, match="`rgb` must be finite"):
        render_slices(rgb, np.zeros((4, 4)), blur_for)
    defocus = np.zeros((4, 4))
    defocus[0, 0] = bad
    with pytest.raises(VrrInputError, match="`defocus_d` must be finite"):
        render_slices(np.zeros((4, 4, 3), np.float32), defocus, blur_for)


def test_one_pixel_image():
    out = render_slices(np.float32([[[0.25, 0.5, 2.0]]]), np.array([[0.6]]), blur_for)
    np.testing.assert_allclose(out, [[[0.25, 0.5, 2.0]]], rtol=1e-6)


def test_single_channel_image():
    rgb = np.random.default_rng(1).random((10, 12, 1)).astype(np.float32)
    out = render_slices(rgb, np.full((10, 12), 0.25), blur_for, crop_energy=1.0)
    np.testing.assert_allclose(out[..., 0], edge_blur(rgb[..., 0], blur_for(0.25, 0)), atol=1e-5)


def test_kernel_calls_once_per_slice_or_per_slice_and_channel():
    defocus = np.zeros((20, 30))
    defocus[:, 10:] = 0.05   # slices 0 and 1 (0.4 of the way)
    defocus[:, 20:] = 2.0    # slice 16; slices 2..15 are empty
    rgb = np.ones((20, 30, 3), np.float32)
    shared = Counting()
    render_slices(rgb, defocus, shared, shared_kernel=True)
    assert sorted(shared.calls) == [(0.0, None), (0.125, None), (2.0, None)]
    each = Counting()
    render_slices(rgb, defocus, each)
    assert sorted(each.calls) == sorted((d, c) for d in (0.0, 0.125, 2.0) for c in range(3))


def test_one_pixel_kernels_are_not_fft_d(fft_calls):
    rng = np.random.default_rng(12)
    rgb = rng.random((20, 30, 3)).astype(np.float32)
    defocus = np.where(np.arange(30) < 15, 0.0, -1.0)[None, :].repeat(20, axis=0)
    render_slices(rgb, defocus, lambda d, c: IDENTITY)
    assert fft_calls == []
    render_slices(rgb, defocus, lambda d, c: IDENTITY if d == 0 else disc(2), shared_kernel=True)
    # only the blurred slice: its weight, three colours and occluding coverage, on one grid
    assert sum(planes(shape) for shape, _ in fft_calls) == 5
    assert len({grid for _, grid in fft_calls}) == 1


def test_only_the_blurred_channels_are_fft_d(fft_calls):
    rgb = np.random.default_rng(13).random((12, 14, 3)).astype(np.float32)

    def kernel(d, channel):  # like a chromatic eye: green in focus, red and blue not
        return IDENTITY if channel == 1 else disc(1 + channel)

    out = render_slices(rgb, np.zeros((12, 14)), kernel, crop_energy=1.0)
    assert sum(planes(shape) for shape, _ in fft_calls) == 3  # red, blue, coverage
    np.testing.assert_array_equal(out[..., 1], rgb[..., 1])
    np.testing.assert_allclose(out[..., 2], edge_blur(rgb[..., 2], disc(3)), atol=1e-5)


def test_blur_is_limited_to_the_slice_box(fft_calls):
    """A small blurred object before an in-focus background: its FFT grid is not the frame."""
    rgb = np.ones((200, 300, 1), np.float32)
    defocus = np.zeros((200, 300))
    defocus[90:110, 140:160] = -1.0
    render_slices(rgb, defocus, lambda d, c: disc(5) if d else IDENTITY, shared_kernel=True)
    (grid,) = {grid for _, grid in fft_calls}  # colour and weight, then occluding coverage
    assert grid[0] <= scipy.fft.next_fast_len(20 + 3 * 5, real=True) + 2 * 5
    assert grid[0] * grid[1] < 200 * 300 / 20


def test_explain_and_progress():
    lines, steps = [], []
    defocus = np.zeros((20, 30))
    defocus[:, 20:] = 1.0
    render_slices(np.ones((20, 30, 3), np.float32), defocus,
                  lambda d, c: disc(3) if d else IDENTITY, shared_kernel=True,
                  explain=lines.append, progress=lambda done, total: steps.append((done, total)))
    text = "\n".join(lines)
    assert "2 active slice(s)" in text and "skipped 7 empty slice(s)" in text
    assert "ΔD +1.000 D (k=+8): 200 px, box 20×10" in text
    assert "kernel 7×7" in text and "1×1, no FFT" in text and "FFT grid" in text
    assert steps == [(1, 2), (2, 2)]


def test_memory_budget_is_enforced():
    calls = Counting()
    with pytest.raises(VrrInputError, match="--max-memory-gb.*--tile-px"):
        render_slices(np.ones((64, 64, 3), np.float32), np.ones((64, 64)), calls,
                      max_memory_bytes=50_000)
    render_slices(np.ones((64, 64, 3), np.float32), np.ones((64, 64)), calls,
                  max_memory_bytes=10**9)


@pytest.mark.parametrize("shared", [False, True])
@pytest.mark.parametrize("workers", [None, -1])
def test_a_slice_blurred_in_strips_of_rows_equals_one_blur(shared, workers):
    """A budget makes a slice's blur go strip by strip (overlap-add): the same image, on one
    core or several, with per-channel or shared kernels, and with a channel in focus (1×1)."""
    rng = np.random.default_rng(17)
    rgb = smooth_texture((120, 70), rng)
    defocus = np.full((120, 70), 1.0)
    defocus[30:80, 10:40] = 0.0
    defocus[60:110, 30:60] = -0.75

    def kernel(d, c):
        if d == 0 or (c == 1 and d < 0):
            return IDENTITY
        return gaussian(0.5 + 2.5 * abs(d) * (1 + 0.2 * (c or 0)))

    whole, lines = render_slices(rgb, defocus, kernel, shared_kernel=shared), []
    thin = render_slices(rgb, defocus, kernel, shared_kernel=shared, workers=workers,
                         max_memory_bytes=600_000, explain=lines.append)
    assert " strips of " in "\n".join(lines)
    np.testing.assert_allclose(thin, whole, atol=2e-6, rtol=0)


@pytest.mark.parametrize("kwargs, message", [
    ({"shared_kernel": True, "crop_energy": 0.0}, "`crop_energy`"),
    ({"depth_order": "by-depth"}, "`depth_order` must be one of 'descending', 'ascending'"),
    ({"occlusion_gap_d": -1}, "`occlusion_gap_d`"),
    ({"workers": 0}, "`workers` must be None, −1"),
    ({"workers": "all"}, "`workers` must be None, −1"),
    ({"max_memory_bytes": 0}, "`max_memory_bytes`"),
    ({"progress": 3}, "`progress` must be callable"),
    ({"step_d": 0}, "`step_d`"),
])
def test_bad_options_are_refused(kwargs, message):
    with pytest.raises(VrrInputError, match=message):
        render_slices(np.ones((4, 4, 3), np.float32), np.zeros((4, 4)), blur_for, **kwargs)


@pytest.mark.parametrize("kernel, message", [
    (np.ones((3, 3)), "must sum to 1"),
    (np.ones((2, 2)) / 4, "must be an odd square"),
    (np.full((3, 3), np.nan), "must be finite"),
])
def test_bad_kernels_from_the_callback_are_refused(kernel, message):
    with pytest.raises(VrrInputError, match=r"`kernel_for\(\+0\.5, None\)` " + message):
        render_slices(np.ones((4, 4, 1), np.float32), np.full((4, 4), 0.5),
                      lambda d, c: kernel, shared_kernel=True)


@pytest.mark.parametrize("rgb, message", [
    (np.ones((4, 4)), "H×W×C image with C = 1 or 3"),
    (np.ones((4, 4, 4)), "C = 1 or 3"),
    (np.ones((4, 4, 3), np.uint8), "linear-light floats"),
])
def test_bad_images_are_refused(rgb, message):
    with pytest.raises(VrrInputError, match=message):
        render_slices(rgb, np.zeros((4, 4)), blur_for)
    with pytest.raises(VrrInputError, match="`defocus_d` must be H×W like `rgb`"):
        render_slices(np.ones((4, 4, 3), np.float32), np.zeros((4, 5)), blur_for)
