"""``vrr lightfield info|refocus|view|depth``: outputs equal the API's, mistakes are one line with
exit status 2."""

import numpy as np
import pytest

import vrr
from vrr import color
from vrr.cli.main import main
from vrr.lightfield.refocus import refocus
from vrr.lightfield.views import lumigraph_view
from vrr.scenes.io import read_image
from vrr.scenes.layers import bar, layered_scene, plane, texture

H, W = 20, 28


@pytest.fixture(scope="module")
def light_field(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lf")
    far = plane(texture("brick", shape=(H, W)), depth_m=4.0)
    near = bar((H, W), depth_m=1.0, columns=(10, 18), rgb=texture("coffee", shape=(H, W)))
    lf = vrr.lightfield_from_layers(layered_scene([near, far], pixel_pitch_rad=0.01), views=3,
                                    baseline_mm=20.0, focus_distance_m=2.0)
    path = vrr.write_npy_lightfield(folder / "bars.npy", lf)
    return lf, path


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_info_describes_the_geometry(capsys, light_field):
    _, path = light_field
    code, out, _ = run(capsys, "lightfield", "info", path)
    assert code == 0
    assert "3×3, centre (1, 1), each 28×20 px" in out
    assert "baseline      20 mm" in out and "100.00 px" in out
    assert "a point at 1 m moves +1.000 px per view step" in out  # 20/1000·100·(1 − 1/2)


def test_info_json_is_valid_json_even_at_infinity(capsys, tmp_path):
    import json

    lf = vrr.LightField(np.zeros((3, 3, 4, 6, 3)), 1.0, 0.01, float("inf"),
                        depth_m=np.full((4, 6), np.inf))
    path = vrr.write_npy_lightfield(tmp_path / "inf.npy", lf)
    code, out, _ = run(capsys, "lightfield", "info", path, "--json")
    info = json.loads(out)
    assert code == 0 and info["focus_distance_m"] == "inf" and info["views"] == [3, 3]
    assert info["depth"]["max_m"] == "inf"


def test_refocus_and_view_write_what_the_api_renders(capsys, light_field, tmp_path):
    lf, path = light_field
    out = tmp_path / "r.exr"
    code, _, err = run(capsys, "lightfield", "refocus", path, "--focus-m", 1, "--aperture-mm", 40,
                       "--aperture", "square", "--out", out, "--explain")
    assert code == 0 and "3×3 views" in err and "depth: the light field's depth" in err
    got, _, _ = read_image(out)
    np.testing.assert_allclose(got, refocus(lf, focus_m=1.0, aperture_mm=40.0,
                                            aperture="square"), atol=1e-6)
    png = tmp_path / "v.png"
    code, _, _ = run(capsys, "lightfield", "view", path, "--position-mm=-10,5", "--method",
                     "lumigraph", "--out", png)
    assert code == 0
    got, _, meta = read_image(png)
    want = lumigraph_view(lf, x_mm=-10.0, y_mm=5.0)
    np.testing.assert_allclose(color.decode(got, "srgb"), want, atol=0.01)


def test_depth_writes_metres_in_a_z_channel(capsys, light_field, tmp_path):
    lf, path = light_field
    out = tmp_path / "d.exr"
    assert run(capsys, "lightfield", "depth", path, "--out", out)[0] == 0
    z, names, _ = read_image(out)
    assert names == ["Z"]
    inner = np.s_[3:-3, 12:16]  # the bar, away from its edges
    assert np.median(z[inner]) == pytest.approx(1.0, rel=0.05)



def test_depth_at_infinity_is_written_as_inf(capsys, tmp_path):
    """A wall at infinity (disparity −1 px per view step against F = 2 m): the sweep's estimates
    scatter about it, and those beyond it (1/z ≤ 0) are infinitely far. The EXR holds +inf
    there (as a scene's depth does), is read back as such, and the command does not fail."""
    wall = plane(texture("brick", shape=(H, W)), depth_m=float("inf"))
    lf = vrr.lightfield_from_layers(layered_scene([wall], pixel_pitch_rad=0.01), views=3,
                                    baseline_mm=20.0, focus_distance_m=2.0)
    path = vrr.write_npy_lightfield(tmp_path / "wall.npy", lf)
    out = tmp_path / "d.exr"
    code, _, err = run(capsys, "lightfield", "depth", path, "--out", out)
    assert code == 0, err
    z, names, _ = read_image(out)
    assert names == ["Z"] and not np.isnan(z).any() and (z > 0).all()
    assert np.isinf(z).any() and np.median(1.0 / z) < 0.05  # far beyond 20 m for most pixels

@pytest.mark.parametrize("argv, message", [
    (["refocus", "{lf}", "--focus-m", "1", "--aperture-mm", "0", "--out", "{tmp}/a.png"],
     "--aperture-mm: must be > 0"),
    (["view", "{lf}", "--position-mm=-100,0", "--out", "{tmp}/a.png"],
     "--position-mm -100,0: outside the camera plane's views"),
    (["view", "{lf}", "--position-mm", "1;2", "--out", "{tmp}/a.png"], "expected X,Y in mm"),
    (["refocus", "{lf}", "--focus-m", "1", "--aperture-mm", "10", "--out", "{tmp}/a.txt"],
     "unknown image type '.txt'"),
    (["view", "{lf}", "--position-mm", "0,0", "--out", "{lf}", "--force"],
     "refusing to write over the input file"),
    (["info", "{tmp}/missing"], "no such file or folder"),
])
def test_mistakes_are_one_line_with_status_2(capsys, light_field, tmp_path, argv, message):
    _, path = light_field
    argv = [a.format(lf=path, tmp=tmp_path) for a in argv]
    code, _, err = run(capsys, "lightfield", *argv)
    assert code == 2
    assert message in err
    assert err.count("\n") == 1


def test_an_hci_folder_with_a_missing_view_is_one_line(capsys, tmp_path):
    folder = tmp_path / "hci"
    folder.mkdir()
    (folder / "parameters.cfg").write_text(
        "[intrinsics]\nfocal_length_mm = 50\nsensor_size_mm = 36\nimage_resolution_x_px = 4\n"
        "image_resolution_y_px = 4\n[extrinsics]\nnum_cams_x = 3\nnum_cams_y = 3\n"
        "baseline_mm = 1\nfocus_distance_m = 2\n")
    code, _, err = run(capsys, "lightfield", "info", folder)
    assert code == 2 and "views missing: input_Cam000.png, input_Cam001.png, input_Cam002.png " \
                         "and 6 more" in err


def _hci(folder, lf):
    """``lf`` written as an HCI-layout folder: parameters.cfg and linear EXR views."""
    from vrr.scenes.io import write_image

    folder.mkdir()
    (folder / "parameters.cfg").write_text(
        "[intrinsics]\nfocal_length_mm = 50\nsensor_size_mm = 36\n"
        f"image_resolution_x_px = {lf.width}\nimage_resolution_y_px = {lf.height}\n"
        f"[extrinsics]\nnum_cams_x = {lf.cols}\nnum_cams_y = {lf.rows}\n"
        f"baseline_mm = {lf.baseline_mm}\nfocus_distance_m = {lf.focus_distance_m}\n")
    for r in range(lf.rows):
        for c in range(lf.cols):
            write_image(folder / f"input_Cam{r * lf.cols + c:03d}.exr", lf.views[r, c])
    return folder


@pytest.mark.parametrize("argv", [
    ["lightfield", "refocus", "{lf}", "--focus-m", "1", "--aperture-mm", "20"],
    ["lightfield", "view", "{lf}", "--position-mm", "0,0"],
    ["lightfield", "lens", "{lf}", "--lens", "fisheye-10mm", "--focus-m", "3"],
    ["simulate", "--lightfield", "{lf}", "--pupil-mm", "1", "--focus-m", "2"],
])
def test_no_output_replaces_a_view_of_an_hci_folder_even_with_force(capsys, light_field,
                                                                     tmp_path, argv):
    """Every file of the folder is an input: writing over one of its views is refused, --force
    or not, and the view is left as it was."""
    folder = _hci(tmp_path / "hci", light_field[0])
    view = folder / "input_Cam004.exr"
    before = view.read_bytes()
    code, _, err = run(capsys, *[a.format(lf=folder) for a in argv], "--out", view, "--force")
    assert code == 2 and "input" in err and err.count("\n") == 1, err
    assert view.read_bytes() == before


def test_depth_is_not_written_over_the_light_fields_own_depth(capsys, tmp_path):
    """A .npy light field's depth side-car (NAME.depth.npy, or the side-car's depth_file) is an
    input of `vrr lightfield depth`, --force or not."""
    wall = plane(texture("brick", shape=(H, W)), depth_m=3.0)
    lf = vrr.lightfield_from_layers(layered_scene([wall], pixel_pitch_rad=0.01), views=3,
                                    baseline_mm=20.0, focus_distance_m=2.0)
    path = vrr.write_npy_lightfield(tmp_path / "wall.npy", lf)
    own = tmp_path / "wall.depth.npy"
    assert own.is_file()
    before = own.read_bytes()
    code, _, err = run(capsys, "lightfield", "depth", path, "--out", own, "--force")
    assert code == 2 and "input" in err, err
    assert own.read_bytes() == before


def test_the_stop_down_advice_works_when_followed(capsys, tmp_path):
    """A lens wider than the camera grid is refused with the largest stop that fits, rounded
    down: giving that stop is accepted (it was rounded up, and refused with the same advice)."""
    wall = plane(texture("brick", shape=(H, W)), depth_m=3.0)
    lf = vrr.lightfield_from_layers(layered_scene([wall], pixel_pitch_rad=0.01), views=7,
                                    baseline_mm=1.0, focus_distance_m=2.0)
    path = vrr.write_npy_lightfield(tmp_path / "wall.npy", lf)
    argv = ["lightfield", "lens", path, "--lens", "double-gauss-50mm", "--focus-m", "3",
            "--out", tmp_path / "l.png"]
    code, _, err = run(capsys, *argv)
    assert code == 2 and "stop it down to at most" in err
    stop = err.split("at most ")[1].split()[0]
    code, _, err = run(capsys, *argv, "--stop-mm", stop)
    assert code == 0, err


def test_an_aperture_wider_than_the_camera_grid_is_refused(capsys, light_field, tmp_path):
    """3×3 views 20 mm apart hold rays to ±30 mm (the outer views' cells): a 60 mm aperture is
    every view, a wider one is not what the light field can show, in the API and the CLI."""
    lf, path = light_field
    refocus(lf, focus_m=1.0, aperture_mm=60.0, aperture="square")
    with pytest.raises(vrr.VrrInputError, match=r"`aperture_mm` 1000: .* at most 60 mm"):
        refocus(lf, focus_m=1.0, aperture_mm=1000.0)
    code, _, err = run(capsys, "lightfield", "refocus", path, "--focus-m", 1, "--aperture-mm",
                       61, "--out", tmp_path / "r.png")
    assert code == 2 and "--aperture-mm 61" in err and err.count("\n") == 1, err
