"""Lens prescriptions and the exact sequential ray trace, against analytic optics.

Oracles: Snell's law at a plane; a single spherical surface focuses a parallel paraxial beam at
n·R/(n − 1); a plano-convex lens (curved side first) has EFL R/(n − 1) whatever its thickness;
the thick-lens lensmaker formula; the entrance pupil of a stop behind a thin lens by the Gaussian
lens equation; the bundled designs' published focal lengths.
"""

import math

import numpy as np
import pytest

from vrr.errors import VrrInputError
from vrr.optics.lens import LENSES, Lens, Surface, read_lens, thin_lens
from vrr.optics.raytrace import RayBundle, focal_point_mm, refract, trace_lens


def test_snell_at_a_plane_surface_both_ways():
    n = 1.5
    lens = Lens((Surface(math.inf, 10.0, n, None, 100.0), Surface(math.inf, 0.0, 1.0, None, 100.0)))
    theta = np.radians([0.0, 10.0, 30.0, 60.0])
    d = np.stack([np.zeros_like(theta), np.sin(theta), np.cos(theta)], axis=1)
    # Trace into the glass only: a one-surface lens would put the exit in glass, so use the
    # refract() primitive for the first face and the full trace for the slab.
    t, ok = refract(d, np.tile([0.0, 0.0, -1.0], (4, 1)), 1.0 / n)
    assert ok.all()
    np.testing.assert_allclose(t[:, 1], np.sin(theta) / n, rtol=0, atol=1e-14)
    out = trace_lens(lens, RayBundle.make(np.zeros((4, 3)) + [0, 0, -1.0], d))
    assert out.alive.all()
    np.testing.assert_allclose(out.directions, d, rtol=0, atol=1e-13)  # a slab bends back
    # a slab of thickness t moves the ray by t·(tan θ − tan θ') at the exit face
    tp = np.arcsin(np.sin(theta) / n)
    shift = 10.0 * (np.tan(theta) - np.tan(tp))
    y_straight = np.tan(theta) * (out.origins[:, 2] + 1.0)
    np.testing.assert_allclose(y_straight - out.origins[:, 1], shift, rtol=0, atol=1e-12)
    back = trace_lens(lens, RayBundle.make(out.origins, -out.directions), backwards=True)
    np.testing.assert_allclose(back.directions, -d, rtol=0, atol=1e-13)


def test_total_internal_reflection_loses_the_ray():
    t, ok = refract([[0.0, math.sin(0.8), math.cos(0.8)]], [[0.0, 0.0, -1.0]], 1.5)
    assert not ok[0]  # sin 0.8 · 1.5 = 1.08 > 1


def test_a_single_spherical_surface_focuses_at_n_r_over_n_minus_one():
    n, r = 1.6, 20.0
    glass = Lens((Surface(r, 200.0, n, None, 30.0), Surface(math.inf, 0.0, 1.0, None, 300.0)))
    rays = RayBundle.make([[0.0, 0.01, -1.0]], [[0.0, 0.0, 1.0]])
    # Trace only the first surface: intersect and refract, then find the axis crossing.
    first = Lens(glass.surfaces[:1] + (Surface(math.inf, 0.0, n, None, 300.0),))
    out = trace_lens(first, rays)
    o, d = out.origins[0], out.directions[0]
    z_focus = o[2] + (-o[1] / d[1]) * d[2]
    assert z_focus == pytest.approx(n * r / (n - 1.0), rel=1e-6)


def test_a_plano_convex_lens_has_efl_r_over_n_minus_one():
    n, r = 1.5168, 25.84
    for t in (2.0, 8.0):
        lens = Lens((Surface(r, t, n, 64.17, 20.0), Surface(math.inf, 0.0, 1.0, None, 20.0)))
        f = r / (n - 1.0)
        assert lens.focal_length_mm == pytest.approx(f, rel=1e-12)
        assert lens.back_focal_distance_mm == pytest.approx(f - t / n, rel=1e-12)
        z, efl = focal_point_mm(lens, height_mm=1e-3)
        assert efl == pytest.approx(f, rel=1e-7)
        assert z == pytest.approx(t + f - t / n, rel=1e-7)
        # a marginal ray focuses nearer (positive spherical aberration)
        assert focal_point_mm(lens, height_mm=8.0)[0] < z - 0.1


def test_the_thick_lensmaker_formula():
    n, r1, r2, t = 1.7, 40.0, -60.0, 6.0
    lens = Lens((Surface(r1, t, n, None, 30.0), Surface(r2, 0.0, 1.0, None, 30.0)))
    power = (n - 1.0) * (1 / r1 - 1 / r2 + (n - 1.0) * t / (n * r1 * r2))
    assert lens.focal_length_mm == pytest.approx(1.0 / power, rel=1e-12)
    assert focal_point_mm(lens, height_mm=1e-3)[1] == pytest.approx(1.0 / power, rel=1e-7)


def test_the_ideal_thin_lens_images_every_point_by_the_lens_equation():
    lens = thin_lens(50.0, aperture_mm=10.0)
    assert lens.focal_length_mm == pytest.approx(50.0, rel=1e-6)
    v = lens.film_distance_mm(2000.0)
    assert v == pytest.approx(1 / (1 / 50 - 1 / 2000), rel=1e-6)
    # rays from a point 2 m away and 100 mm off axis meet the film at its paraxial image
    y = np.linspace(-4.9, 4.9, 11)
    o = np.zeros((y.size, 3)) + [0.0, 100.0, -2000.0]
    out = trace_lens(lens, RayBundle.make(o, np.stack([0 * y, y - 100.0, 0 * y + 2000.0], axis=1)))
    assert out.alive.all()
    hit = out.origins[:, 1] + (v - out.origins[:, 2]) * out.directions[:, 1] / out.directions[:, 2]
    spread = np.abs(hit + 100.0 * v / 2000.0).max()
    assert spread < 1e-9  # mm: an ideal lens is aberration-free at every conjugate
    film = np.stack([0 * y, hit, 0 * y + v], axis=1)  # back from the film: the same paths
    back = trace_lens(lens, RayBundle.make(film, -out.directions), backwards=True)
    assert back.alive.all()
    forward = RayBundle.make(o, np.stack([0 * y, y - 100.0, 0 * y + 2000.0], axis=1))
    np.testing.assert_allclose(back.directions, -forward.directions, rtol=0, atol=1e-12)


def test_the_entrance_pupil_of_a_stop_behind_a_thin_lens():
    f, d, stop = 50.0, 20.0, 8.0
    lens = Lens((Surface(math.inf, d, 1.0, None, 30.0, False, f),
                 Surface(math.inf, 0.0, 1.0, None, stop, True)))
    z, diameter = lens.entrance_pupil()
    assert z == pytest.approx(d * f / (f - d), rel=1e-4)
    assert diameter == pytest.approx(stop * f / (f - d), rel=1e-4)
    # a ray aimed at the entrance pupil's rim passes the stop's rim
    u = 0.05
    y0 = diameter / 2 - u * z
    out = trace_lens(lens, RayBundle.make([[0.0, y0 - u, -1.0]], [[0.0, u, 1.0]]), stop_scale=1.001)
    assert out.alive[0]
    assert out.origins[0, 1] == pytest.approx(stop / 2, rel=1e-3)


def test_apertures_vignette():
    lens = thin_lens(50.0, aperture_mm=10.0)
    rays = RayBundle.make([[0.0, 4.9, -1.0], [0.0, 5.1, -1.0]], [[0.0, 0.0, 1.0]] * 2)
    assert trace_lens(lens, rays).alive.tolist() == [True, False]
    assert trace_lens(lens, rays, stop_scale=0.5).alive.tolist() == [False, False]


@pytest.mark.parametrize(("name", "published"), [("double-gauss-50mm", 50.0),
                                                 ("fisheye-10mm", 10.0)])
def test_the_bundled_lenses_have_their_published_focal_lengths(name, published):
    lens = read_lens(name)
    assert lens.published_focal_length_mm == published
    assert lens.focal_length_mm == pytest.approx(published, rel=0.01)
    # the exact trace near the axis agrees with the paraxial optics
    z, efl = focal_point_mm(lens, height_mm=1e-3)
    assert efl == pytest.approx(lens.focal_length_mm, rel=1e-6)
    assert z == pytest.approx(lens.length_mm + lens.back_focal_distance_mm, rel=1e-6)
    assert lens.surfaces[lens.stop_index].stop
    assert set(LENSES) == {"double-gauss-50mm", "fisheye-10mm"}


def test_the_double_gauss_is_f2_and_the_fisheye_sees_beyond_150_degrees():
    dg = read_lens("double-gauss-50mm")
    assert dg.f_number == pytest.approx(2.0, abs=0.05)
    fe = read_lens("fisheye-10mm")
    # the published field is 155.9°: light from 75° off axis reaches the film, from 80° none
    # does; the double Gauss (22° half field) passes nothing from 40°
    y = np.linspace(-300.0, 300.0, 6001)
    o = np.stack([0 * y, y, 0 * y - 40.0], axis=1)

    def passed(lens, degrees):
        a = math.radians(degrees)
        return trace_lens(lens, RayBundle.make(o, [0.0, math.sin(a), math.cos(a)])).alive.sum()

    assert passed(fe, 75.0) > 3 and passed(fe, 80.0) == 0
    assert passed(dg, 10.0) > 3 and passed(dg, 40.0) == 0


@pytest.mark.parametrize(("text", "message"), [
    ("radius_mm thickness_mm nd aperture_mm\n10 x 1.5 5\n", "line 2: `thickness_mm` must be"),
    ("radius_mm thickness_mm nd\n10 1 1.5\n", "missing column(s) aperture_mm"),
    ("radius_mm thickness_mm nd aperture_mm colour\n", "unknown column(s) colour"),
    ("radius_mm thickness_mm nd aperture_mm\n0 1 1.5 5\n", "write inf for a plane"),
    ("radius_mm thickness_mm nd aperture_mm\n10 1 0.5 5\n", "`nd` must be a refractive index"),
    ("radius_mm thickness_mm nd aperture_mm\n10 1 1.5\n", "3 value(s) for 4 columns"),
    ("radius_mm thickness_mm nd aperture_mm\n2 1 1.5 5\n", "no cap 5 mm across"),
    ("radius_mm thickness_mm nd aperture_mm\n10 1 1.5 5\n-10 1 1.5 5\n", "must leave the light"),
    ("radius_mm thickness_mm nd aperture_mm\nstop 1 air 5\nstop 1 air 5\n10 1 1.5 8\n"
     "-10 1 air 8\n", "more than one surface is `stop`"),
    ("# only comments\n", "no surfaces"),
])
def test_mistakes_in_a_lens_file_are_one_line(tmp_path, text, message):
    path = tmp_path / "bad.lens"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(VrrInputError) as info:
        read_lens(path)
    assert message in str(info.value)
    assert str(path) in str(info.value)
    assert "\n" not in str(info.value)


def test_a_missing_lens_file_names_the_bundled_ones(tmp_path):
    with pytest.raises(VrrInputError, match="double-gauss-50mm"):
        read_lens(tmp_path / "nope.lens")


def test_a_csv_table_reads_like_the_text_one(tmp_path):
    path = tmp_path / "pcx.csv"
    path.write_text("# focal_length_mm: 49.95\nradius_mm,thickness_mm,nd,vd,aperture_mm\n"
                    "25.84,4,1.5168,64.17,20\ninf,0,air,-,20\n", encoding="utf-8")
    lens = read_lens(path)
    assert lens.surfaces[0].abbe == 64.17 and lens.surfaces[1].abbe is None
    assert lens.focal_length_mm == pytest.approx(25.84 / 0.5168, rel=1e-12)
