"""Light fields: geometry, exact synthetic views of layered scenes, and their files (HCI folders,
.npy + JSON side-car, PFM depth)."""

import json
import math

import numpy as np
import OpenImageIO as oiio
import pytest

import vrr
from vrr import color
from vrr.errors import VrrInputError
from vrr.lightfield.formats import read_depth_map, read_pfm
from vrr.lightfield.synthetic import layered_view
from vrr.scenes.layers import bar, layered_scene, plane, texture

H, W = 24, 32


def _scene(near_columns=(12, 20)):
    """A textured bar at 1 m over a textured plane at 4 m; f_px = 100 (pitch 0.01 rad)."""
    far = plane(texture("brick", shape=(H, W)), depth_m=4.0, name="far")
    near = bar((H, W), depth_m=1.0, columns=near_columns, rgb=texture("astronaut", shape=(H, W)),
               name="near")
    return layered_scene([near, far], pixel_pitch_rad=0.01), far, near


def test_geometry_follows_the_hci_conventions():
    lf = vrr.LightField(np.zeros((3, 5, 4, 6, 3)), 2.0, 0.01, 2.0)
    assert lf.centre_index == (1, 2)
    assert lf.position_mm(0, 0) == (-4.0, 2.0)  # top left: x left (−), y up (+)
    assert lf.position_mm(2, 4) == (4.0, -2.0)
    assert np.allclose(lf.positions_mm()[0, 4], (4.0, 2.0))
    # d = b/1000·f_px·(1/z − 1/F): 2/1000·100·(1 − 0.5) = 0.1 px, positive in front of F
    assert lf.disparity_px(1.0) == pytest.approx(0.1)
    assert lf.disparity_px(2.0) == pytest.approx(0.0)
    assert lf.disparity_px(math.inf) == pytest.approx(-0.1)
    assert lf.depth_of_disparity(0.1) == pytest.approx(1.0)
    assert lf.depth_of_disparity(-0.1) == math.inf
    dx, dy = lf.shift_px(2.0, 2.0, 1.0)  # right and up: the point moves left and down
    assert dx == pytest.approx(-0.1) and dy == pytest.approx(0.1)


def test_a_view_of_a_plane_is_its_texture_shifted_by_the_disparity():
    """b = 10 mm, f_px = 100, F = inf: a plane at 1 m has d = 1 px per view step, so view (r, c)
    shows at column u − (c − c0), row v − (r − r0) what the centre view shows at (u, v)."""
    tex = texture("coffee", shape=(H, W))
    scene = layered_scene([plane(tex, depth_m=1.0)], pixel_pitch_rad=0.01)
    lf = vrr.lightfield_from_layers(scene, views=5, baseline_mm=10.0, focus_distance_m=math.inf)
    assert lf.disparity_px(1.0) == pytest.approx(1.0)
    for r, c in [(0, 0), (0, 4), (3, 1), (2, 2)]:
        dr, dc = r - 2, c - 2
        view = lf.views[r, c]
        # view[v', u'] = tex[v' + dr, u' + dc] inside the frame
        got = view[max(0, -dr):H - max(0, dr), max(0, -dc):W - max(0, dc)]
        want = tex[max(0, dr):H + min(0, dr), max(0, dc):W + min(0, dc)]
        np.testing.assert_allclose(got, want, atol=1e-6)


def test_a_side_view_sees_what_the_near_layer_hides_in_the_centre_view():
    scene, far, near = _scene()
    # F = 4 m: the far plane has zero disparity, the bar at 1 m d = 10/1000·100·0.75 = 0.75 px
    lf = vrr.lightfield_from_layers(scene, views=5, baseline_mm=10.0, focus_distance_m=4.0)
    centre = lf.centre_view
    np.testing.assert_allclose(centre[:, 12:20], near.rgb[:, 12:20], atol=1e-6)
    np.testing.assert_allclose(centre[:, :12], far.rgb[:, :12], atol=1e-6)
    # view (2, 4) (x = +20 mm): the bar moves left by 1.5 px, uncovering columns 18.5–20
    side = lf.views[2, 4]
    np.testing.assert_allclose(side[:, 19:21], far.rgb[:, 19:21], atol=1e-6)
    # view[u'] = layer(u' + 1.5): columns 11–17 sample the bar alone
    np.testing.assert_allclose(side[:, 11:18], near.rgb[:, 12:19] * 0.5 + near.rgb[:, 13:20]
                               * 0.5, atol=1e-6)
    assert lf.depth_m[0, 15] == pytest.approx(1.0) and lf.depth_m[0, 0] == pytest.approx(4.0)


def test_a_tilted_layer_is_re_projected_through_its_own_depth():
    """A plane tilted along the columns seen from x: each column moves by its own disparity
    (1/z affine in the column), the inverse found by fixed-point iteration."""
    from vrr.scenes.layers import tilted_plane

    ramp = np.broadcast_to(np.linspace(0.0, 1.0, W, dtype=np.float32)[None, :, None], (H, W, 1))
    layer = tilted_plane(ramp, depth_first_m=1.0, depth_last_m=2.0)
    scene = layered_scene([layer], pixel_pitch_rad=0.01)
    view = layered_view(scene, x_mm=10.0, y_mm=0.0, focus_distance_m=math.inf)
    # centre column u at vergence g(u) = 1 − 0.5·u/(W−1) appears at u' = u − 1·g(u)
    u = np.arange(4, W - 4, dtype=np.float64)
    g = 1.0 - 0.5 * u / (W - 1)
    target = u - g
    got = np.interp(target, np.arange(W), view[10, :, 0])
    np.testing.assert_allclose(got, u / (W - 1), atol=2e-3)


def test_npy_round_trip_keeps_views_geometry_and_depth(tmp_path):
    scene, _, _ = _scene()
    lf = vrr.lightfield_from_layers(scene, views=3, baseline_mm=1.5, focus_distance_m=math.inf,
                                    name="bars")
    out = vrr.write_npy_lightfield(tmp_path / "lf.npy", lf)
    meta = json.loads((tmp_path / "lf.json").read_text())
    assert meta["focus_distance_m"] == "inf" and meta["baseline_mm"] == 1.5
    back = vrr.load_lightfield(out)
    np.testing.assert_array_equal(back.views, lf.views)
    np.testing.assert_array_equal(back.depth_m, lf.depth_m)
    assert (back.baseline_mm, back.pixel_pitch_rad, back.focus_distance_m, back.name) == \
        (1.5, lf.pixel_pitch_rad, math.inf, "bars")
    with pytest.raises(VrrInputError, match="--force"):
        vrr.write_npy_lightfield(out, lf)


def _write_png(path, counts):
    spec = oiio.ImageSpec(counts.shape[1], counts.shape[0], counts.shape[2], "uint8")
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    assert out.write_image(np.ascontiguousarray(counts, dtype=np.uint8))
    out.close()


def _write_pfm(path, img):
    """A little-endian one-channel PFM, bottom row first (the format's order)."""
    h, w = img.shape
    data = np.ascontiguousarray(img[::-1], dtype="<f4").tobytes()
    path.write_bytes(f"Pf\n{w} {h}\n-1.0\n".encode("ascii") + data)


_CFG = """[intrinsics]
focal_length_mm = 100
image_resolution_x_px = {w}
image_resolution_y_px = {h}
sensor_size_mm = 35
fstop = 100

[extrinsics]
num_cams_x = {nx}
num_cams_y = {ny}
baseline_mm = {b}
focus_distance_m = 3.5
center_cam_x_m = 0
"""


def _hci_folder(folder, *, nx=3, ny=3, w=8, h=6, b="2.5", skip=None, odd_size=None):
    folder.mkdir()
    (folder / "parameters.cfg").write_text(_CFG.format(w=w, h=h, nx=nx, ny=ny, b=b))
    for k in range(nx * ny):
        if k == skip:
            continue
        size = (h + 1, w) if k == odd_size else (h, w)
        counts = np.empty(size + (3,), np.uint8)
        counts[..., 0] = 10 * k  # the index, to check the row-major order
        counts[..., 1] = np.arange(size[1])[None, :] * 20
        counts[..., 2] = 200
        _write_png(folder / f"input_Cam{k:03d}.png", counts)
    return folder


def test_an_hci_folder_loads_as_it_comes(tmp_path):
    folder = _hci_folder(tmp_path / "scene")
    depth = np.linspace(1.0, 2.0, 48, dtype=np.float32).reshape(6, 8)
    _write_pfm(folder / "gt_depth_lowres.pfm", depth)
    lf = vrr.load_lightfield(folder, depth=folder / "gt_depth_lowres.pfm")
    assert (lf.rows, lf.cols, lf.height, lf.width) == (3, 3, 6, 8)
    assert lf.focal_px == pytest.approx(100 / 35 * 8)  # focal/sensor·max(W, H)
    assert lf.baseline_mm == 2.5 and lf.focus_distance_m == 3.5 and lf.encoding == "srgb"
    for r in range(3):
        for c in range(3):  # Cam index = r·num_cams_x + c, sRGB-decoded
            want = color.decode(np.float32([10 * (3 * r + c) / 255.0]), "srgb")[0]
            assert lf.views[r, c, 0, 0, 0] == pytest.approx(want, abs=1e-6)
    np.testing.assert_allclose(lf.views[0, 0, 0, :, 1],
                               color.decode(np.arange(8) * 20 / 255.0, "srgb"), atol=1e-6)
    np.testing.assert_allclose(lf.depth_m, depth)  # the PFM's top row first
    np.testing.assert_allclose(read_pfm(folder / "gt_depth_lowres.pfm"), depth)


@pytest.mark.parametrize("case, message", [
    (dict(skip=4), r"views missing: input_Cam004\.png; num_cams_x × num_cams_y = 3×3"),
    (dict(odd_size=2), r"input_Cam002\.png: 8×7 px, but parameters\.cfg gives "
                       r"image_resolution_x_px × _y_px = 8×6"),
    (dict(b="0"), r"\[extrinsics\] baseline_mm must be > 0 mm; got '0'"),
    (dict(b="-1.5"), r"\[extrinsics\] baseline_mm must be > 0 mm; got '-1.5'"),
])
def test_a_broken_hci_folder_is_refused_with_one_line(tmp_path, case, message):
    folder = _hci_folder(tmp_path / "broken", **case)
    with pytest.raises(VrrInputError, match=message) as info:
        vrr.load_lightfield(folder)
    assert "\n" not in str(info.value)


def test_a_cfg_without_a_required_key_names_it(tmp_path):
    folder = _hci_folder(tmp_path / "nokey")
    cfg = folder / "parameters.cfg"
    cfg.write_text(cfg.read_text().replace("focus_distance_m = 3.5\n", ""))
    with pytest.raises(VrrInputError, match=r"parameters\.cfg: \[extrinsics\] focus_distance_m "
                                            "is missing"):
        vrr.load_lightfield(folder)


def test_a_light_field_refuses_views_it_cannot_hold():
    with pytest.raises(VrrInputError, match="odd number of views"):
        vrr.LightField(np.zeros((2, 3, 4, 4, 3)), 1.0, 0.01, 1.0)
    with pytest.raises(VrrInputError, match="baseline_mm"):
        vrr.LightField(np.zeros((3, 3, 4, 4, 3)), 0.0, 0.01, 1.0)
    with pytest.raises(VrrInputError, match="depth_m"):
        vrr.LightField(np.zeros((3, 3, 4, 4, 3)), 1.0, 0.01, 1.0, depth_m=np.zeros((4, 4)))


def _write_exr(path, pixels, names):
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], "float")
    spec.channelnames = tuple(names)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    assert out.write_image(np.ascontiguousarray(pixels, dtype=np.float32))
    out.close()


def test_exr_views_are_linear_and_an_exr_depth_gives_its_z_channel(tmp_path):
    folder = tmp_path / "exr"
    folder.mkdir()
    (folder / "parameters.cfg").write_text(_CFG.format(w=5, h=4, nx=1, ny=3, b="1"))
    for k in range(3):
        _write_exr(folder / f"input_Cam{k:03d}.exr", np.full((4, 5, 3), 0.25 * k + 2.0),
                   ["R", "G", "B"])  # HDR values above 1 stay as they are
    depth = np.full((4, 5, 2), 1.5, np.float32)
    depth[..., 0] = 9.0  # a channel that is not Z
    _write_exr(folder / "depth.exr", depth, ["A", "Z"])
    lf = vrr.read_hci(folder, depth=folder / "depth.exr")
    assert (lf.rows, lf.cols, lf.encoding) == (3, 1, "linear")
    assert [float(lf.views[r, 0, 0, 0, 0]) for r in range(3)] == [2.0, 2.25, 2.5]
    np.testing.assert_array_equal(lf.depth_m, 1.5)
    with pytest.raises(VrrInputError, match=r"depth\.exr: the depth map is 5×4 px, the views "
                                            r"are 6×4"):
        read_depth_map(folder / "depth.exr", (4, 6))
