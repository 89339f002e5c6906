"""Colour glue: sRGB channel weights over wavelength, luminance weights, encodings."""

import numpy as np
import pytest

from vrr.color import (
    CHANNEL_WAVELENGTHS_NM,
    XYZ_TO_SRGB,
    cie1931_cmfs,
    colour_science,
    decode,
    encode,
    luminance_weights,
    srgb_channel_weights,
)
from vrr.errors import VrrInputError


def test_channel_weights_are_the_clipped_srgb_matching_functions_ordered_by_wavelength():
    w = srgb_channel_weights()
    assert w.shape == (3, CHANNEL_WAVELENGTHS_NM.size)
    # independently: CIE 1931 2° CMFs (colour-science's table) through IEC 61966-2-1's
    # XYZ → linear sRGB matrix, negative lobes clipped, each channel scaled to unit sum
    cmfs = colour_science().MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    xyz = cmfs[CHANNEL_WAVELENGTHS_NM].T
    m = np.array([[3.2404542, -1.5371385, -0.4985314], [-0.9692660, 1.8760108, 0.0415560],
                  [0.0556434, -0.2040259, 1.0572252]])
    rgb = np.clip(m @ xyz, 0, None)
    np.testing.assert_allclose(w, rgb / rgb.sum(axis=1, keepdims=True), rtol=2e-3, atol=1e-5)
    centroid = w @ CHANNEL_WAVELENGTHS_NM
    assert centroid[0] > centroid[1] > centroid[2]  # R longest, B shortest
    assert 590 < centroid[0] < 620 and 440 < centroid[2] < 465


def test_bundled_tables_and_transfer_are_colour_sciences():
    # vrr carries the CMF table, the IEC matrix and the sRGB curves so that a render does not
    # import colour-science; they must be colour-science's to the digit
    colour = colour_science()
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    wl, xyz = cie1931_cmfs()
    np.testing.assert_array_equal(wl, cmfs.wavelengths)
    np.testing.assert_allclose(xyz, cmfs.values, rtol=1e-9, atol=0)
    np.testing.assert_array_equal(XYZ_TO_SRGB, colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB)
    x = np.concatenate([np.linspace(-0.1, 1.2, 2001), [0.0031308, 0.04045, np.nan]])
    np.testing.assert_allclose(encode(x, "srgb"), colour.cctf_encoding(x, function="sRGB"),
                               rtol=2e-6, atol=1e-7)
    np.testing.assert_allclose(decode(x, "srgb"), colour.cctf_decoding(x, function="sRGB"),
                               rtol=2e-6, atol=1e-7)


def test_luminance_weights_peak_near_555nm():
    y = luminance_weights()
    assert y.shape == (1, CHANNEL_WAVELENGTHS_NM.size)
    assert CHANNEL_WAVELENGTHS_NM[np.argmax(y)] in (550.0, 560.0)


@pytest.mark.parametrize("bad", [[np.nan, 500.0], [300.0], [], [500.0, np.inf]])
def test_bad_wavelengths(bad):
    with pytest.raises(VrrInputError, match="wavelengths_nm"):
        srgb_channel_weights(bad)
    with pytest.raises(VrrInputError, match="wavelengths_nm"):
        luminance_weights(bad)


def test_srgb_round_trip_nd_and_linear_passthrough():
    x = np.linspace(0, 1, 24, dtype=np.float32).reshape(2, 3, 4)
    np.testing.assert_allclose(decode(encode(x, "srgb"), "srgb"), x, atol=1e-6)
    assert encode(x, "srgb")[1, 1, 1] > x[1, 1, 1]  # the sRGB curve lifts mid-tones
    np.testing.assert_array_equal(encode(x, "linear"), x)
    assert decode(np.float32(0.5), "srgb") == pytest.approx(0.21404, abs=1e-5)
    with pytest.raises(VrrInputError, match="encoding"):
        encode(x, "gamma22")


def test_channel_wavelengths_strata():
    from vrr.color import channel_wavelengths

    wl, w = channel_wavelengths(1)
    np.testing.assert_allclose(wl, srgb_channel_weights() @ CHANNEL_WAVELENGTHS_NM)  # centroids
    np.testing.assert_allclose(w, np.eye(3))
    wl3, w3 = channel_wavelengths(3)
    assert wl3.shape == (9,) and np.all(np.diff(wl3[:3]) > 0)
    # each channel's three strata carry equal weight of that channel
    np.testing.assert_allclose(w3[0, :3], w3[0, 0], rtol=1e-12)
    full, wf = channel_wavelengths("spectral")
    np.testing.assert_array_equal(full, CHANNEL_WAVELENGTHS_NM)
    with pytest.raises(VrrInputError, match="wavelengths_per_channel"):
        channel_wavelengths(0)
