"""Render a ray-traced light field with Mitsuba 3 in the HCI layout that vrr reads.

Needs Mitsuba 3 (``pip install mitsuba``, or ``pip install -e ".[raytrace]"``); CPU only (the
``scalar_rgb`` variant). Not a dependency of vrr or of its tests.

    python examples/mitsuba_lightfield.py --out /tmp/mitsuba_lf
    python -m vrr lightfield info /tmp/mitsuba_lf

The scene, in metres, cameras on the plane z = 0 looking down −z (x right, y up): a textured
back plane at 4 m, a tilted textured plane from 1.8 m (bottom) to 3 m, a textured sphere at
1.5 m and a textured vertical bar at 1 m. With ``--lighting emissive`` (the default) every
surface emits its texture (black BSDF, black sky): the images are the exact ray-traced
projection, with exact occlusion and perspective, and the only Monte Carlo noise is that of
sampling each pixel's area (and, for a thin lens, its aperture). ``--lighting ambient`` makes
the surfaces diffuse under a uniform white sky instead (shading noise as well).

View (r, c) sits at x = (c − c0)·b, y = (r0 − r)·b (docs/conventions.md, sections 16 and 19),
with parallel optical axes; each sensor is shifted (Mitsuba's ``principal_point_offset_x``/``_y``,
fractions of the film's width and height; +x moves the image left, +y moves it up) by
f_px·(X, Y)/F px so that the plane at F = ``--focus-m`` has zero disparity. The output folder
holds ``parameters.cfg``, ``input_CamNNN.exr`` (linear RGB) and ``gt_depth_lowres.pfm``, the
centre view's depth in metres along the axis (each pixel's depth within 0.1 px of its centre:
the position AOV rendered 5× finer, one sample per sub-pixel, the middle sub-pixel kept). The
folder is written beside itself under a temporary name (``.NAME.vrr-tmp-…``, removed on any
error and on SIGTERM; what a SIGKILL leaves is removed by the next run) and renamed at the end;
an existing ``--out`` is replaced only with ``--force`` (and only if it is a light-field folder
this script wrote).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

FOCAL_MM, SENSOR_MM = 50.0, 36.0  # f_px = FOCAL_MM / SENSOR_MM · max(W, H), as in HCI data
MARKER = ".mitsuba_lightfield"  # written into the folders this script makes (for --force)

#: The scene's depths, metres (for the check and the benchmark).
DEPTHS = {"bar": 1.0, "sphere": 1.5, "tilted near": 1.8, "tilted far": 3.0, "back": 4.0}


def import_mitsuba(variant="scalar_rgb"):
    """``mitsuba`` with ``variant`` set, or None when it is not installed."""
    try:
        import mitsuba as mi
    except ImportError:
        return None
    mi.set_variant(variant)
    return mi


def _texture(mi, name, shape):
    from vrr.scenes.layers import texture  # linear light in [0, 1], skimage pictures

    rgb = np.ascontiguousarray(texture(name, shape=shape), np.float32)
    return {"type": "bitmap", "bitmap": mi.Bitmap(rgb), "raw": True, "filter_type": "bilinear"}


def scene_dict(mi, *, lighting="emissive", near_bar=False):
    """The scene as Mitsuba dicts (no sensor): name → shape, plus the integrator and sky.

    ``near_bar`` adds a horizontal textured bar at 0.4 m, 8 mm tall, at x −0.17 … −0.07 m,
    y 0.001 … 0.009 m (in front of the bar's right edge: the benchmark's eye scene)."""
    T = mi.ScalarTransform4f

    def surface(shape, texture_name, tex_shape):
        tex = _texture(mi, texture_name, tex_shape)
        if lighting == "emissive":
            shape["bsdf"] = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.0}}
            shape["emitter"] = {"type": "area", "radiance": tex}
        else:
            shape["bsdf"] = {"type": "diffuse", "reflectance": tex}
        return shape

    b = DEPTHS
    scene = {
        "type": "scene",
        # a rectangle is [-1, 1]² in the xy plane facing +z: scale, then place
        "back": surface({"type": "rectangle",
                         "to_world": T().translate([0, 0, -b["back"]]).scale([2.2, 1.7, 1])},
                        "brick", (512, 660)),
        "bar": surface({"type": "rectangle",
                        "to_world": T().translate([-0.16, 0, -b["bar"]]).scale([0.04, 0.6, 1])},
                       "astronaut", (512, 128)),
        "sphere": surface({"type": "sphere", "center": [0.25, 0.12, -b["sphere"]],
                           "radius": 0.12}, "chelsea", (256, 512)),
    }
    # the tilted plane: bottom edge at y = −0.45, z = −1.8; top edge at y = −0.25, z = −3.0
    y0, z0, y1, z1 = -0.45, -b["tilted near"], -0.25, -b["tilted far"]
    half_len = 0.5 * math.hypot(y1 - y0, z1 - z0)
    tilt_deg = math.degrees(math.atan2(z0 - z1, y1 - y0))  # rotation of +y towards −z
    scene["tilted"] = surface(
        {"type": "rectangle",
         "to_world": T().translate([0.0, (y0 + y1) / 2, (z0 + z1) / 2])
         .rotate([1, 0, 0], -tilt_deg).scale([0.9, half_len, 1])},
        "coffee", (256, 512))
    if near_bar:
        scene["near bar"] = surface(
            {"type": "rectangle",
             "to_world": T().translate([-0.12, 0.005, -0.4]).scale([0.05, 0.004, 1])},
            "camera", (64, 512))
    if lighting == "emissive":
        scene["integrator"] = {"type": "path", "max_depth": 1}
    else:
        scene["integrator"] = {"type": "path", "max_depth": 2}
        scene["sky"] = {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}}
    return scene


def focal_px(size, focal_mm=FOCAL_MM):
    return focal_mm / SENSOR_MM * max(size)


def sensor(mi, *, x_mm, y_mm, size, focus_m, spp, seed=0, aperture_mm=None, lens_focus_m=None,
           scale=1, focal_mm=FOCAL_MM, centre_m=(0.0, 0.0), dcol=0.0, drow=0.0):
    """A camera at (x, y) mm on the camera plane looking down −z, its sensor shifted so that the
    plane at ``focus_m`` has zero disparity; a thin lens of diameter ``aperture_mm`` focused at
    ``lens_focus_m`` instead of a pinhole when given (no shift: for the centre only).

    ``centre_m`` places the camera plane's origin (metres, x right, y up); ``dcol``, ``drow``
    read the image at every pixel + (dcol, drow) px (a further sensor shift)."""
    w, h = size
    f = focal_px(size, focal_mm)
    x, y = x_mm / 1000.0 + centre_m[0], y_mm / 1000.0 + centre_m[1]
    fov = math.degrees(2.0 * math.atan(w / 2.0 / f))
    cam = {"fov": fov, "fov_axis": "x",
           "to_world": mi.ScalarTransform4f().look_at(origin=[x, y, 0], target=[x, y, -1],
                                                      up=[0, 1, 0]),
           "film": {"type": "hdrfilm", "width": w * scale, "height": h * scale,
                    "rfilter": {"type": "box"}, "pixel_format": "rgb"},
           "sampler": {"type": "independent", "sample_count": spp, "seed": seed}}
    if aperture_mm is None:
        cam.update(type="perspective",
                   principal_point_offset_x=(-f * x_mm / 1000.0 / focus_m + dcol) / w,
                   principal_point_offset_y=(f * y_mm / 1000.0 / focus_m + drow) / h)
    else:
        if x_mm or y_mm:
            raise ValueError("a thin-lens camera is only made at the centre view")
        cam.update(type="thinlens", aperture_radius=aperture_mm / 2000.0,
                   focus_distance=lens_focus_m)
    return mi.load_dict(cam)


def render(mi, scene, cam):
    """Linear RGB float32 (H, W, 3)."""
    return np.array(mi.render(scene, sensor=cam), dtype=np.float32)[..., :3]


def render_depth(mi, scene_spec, *, size, focus_m, seed=0, focal_mm=FOCAL_MM,
                 centre_m=(0.0, 0.0)):
    """The centre view's depth, metres along the axis, at each pixel's centre."""
    spec = dict(scene_spec)
    spec["integrator"] = {"type": "aov", "aovs": "pos:position"}
    scene = mi.load_dict(spec)
    fine = np.array(mi.render(scene, sensor=sensor(mi, x_mm=0.0, y_mm=0.0, size=size,
                                                   focus_m=focus_m, spp=1, seed=seed, scale=5,
                                                   focal_mm=focal_mm, centre_m=centre_m)))
    z = -fine[2::5, 2::5, 2]  # the middle sub-pixel of 5×5; channels pos.x, .y, .z
    return np.ascontiguousarray(z, np.float32)


def write_pfm(path, depth):
    h, w = depth.shape
    with open(path, "wb") as f:
        f.write(f"Pf\n{w} {h}\n-1\n".encode("ascii"))
        f.write(np.ascontiguousarray(depth[::-1], "<f4").tobytes())


def write_cfg(path, *, size, views, baseline_mm, focus_m, focal_mm=FOCAL_MM):
    w, h = size
    path.write_text(
        "[intrinsics]\n"
        f"focal_length_mm = {focal_mm}\nsensor_size_mm = {SENSOR_MM}\n"
        f"image_resolution_x_px = {w}\nimage_resolution_y_px = {h}\n\n"
        "[extrinsics]\n"
        f"num_cams_x = {views}\nnum_cams_y = {views}\n"
        f"baseline_mm = {baseline_mm}\nfocus_distance_m = {focus_m}\n\n"
        "[meta]\nrenderer = Mitsuba 3 (examples/mitsuba_lightfield.py)\n", encoding="utf-8")


def render_lightfield(out, *, views=7, size=(160, 120), baseline_mm=18.0, focus_m=2.0, spp=64,
                      lighting="emissive", force=False, variant="scalar_rgb", log=print,
                      focal_mm=FOCAL_MM, centre_m=(0.0, 0.0), near_bar=False):
    """Render the light field into the folder ``out`` (HCI layout); returns its path.

    ``focal_mm`` (on a ``SENSOR_MM`` sensor) and ``centre_m`` (the camera plane's origin, m)
    frame another part of the scene (the benchmark's eye uses a narrow one)."""
    from vrr.errors import VrrInputError
    from vrr.scenes.io import write_image

    out = Path(out)
    if out.exists() or out.is_symlink():
        if not force:
            raise VrrInputError(f"{out} exists; give --force to replace it or choose another "
                                "--out")
        if not (out.is_dir() and (out / MARKER).is_file()):
            raise VrrInputError(f"{out} is not a folder this script wrote; refusing to replace "
                                "it even with --force; choose another --out")
    mi = import_mitsuba(variant)
    if mi is None:
        raise VrrInputError("Mitsuba 3 is not installed; pip install mitsuba")
    out.parent.mkdir(parents=True, exist_ok=True)
    started = time.time()
    for stale in out.parent.glob(f".{out.name}.vrr-tmp-*"):  # a killed run's partial folder
        if stale.is_dir() and stale.stat().st_mtime < started:
            shutil.rmtree(stale, ignore_errors=True)
    # SIGTERM ends the run through the cleanup below, as Ctrl-C does
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.vrr-tmp-", dir=out.parent))
    try:
        spec = scene_dict(mi, lighting=lighting, near_bar=near_bar)
        scene = mi.load_dict(spec)
        c0 = views // 2
        t0 = time.perf_counter()
        for r in range(views):
            for c in range(views):
                cam = sensor(mi, x_mm=(c - c0) * baseline_mm, y_mm=(c0 - r) * baseline_mm,
                             size=size, focus_m=focus_m, spp=spp, seed=r * views + c,
                             focal_mm=focal_mm, centre_m=centre_m)
                write_image(tmp / f"input_Cam{r * views + c:03d}.exr", render(mi, scene, cam))
            log(f"row {r + 1}/{views} rendered ({time.perf_counter() - t0:.0f} s)")
        write_pfm(tmp / "gt_depth_lowres.pfm", render_depth(
            mi, spec, size=size, focus_m=focus_m, focal_mm=focal_mm, centre_m=centre_m))
        write_cfg(tmp / "parameters.cfg", size=size, views=views, baseline_mm=baseline_mm,
                  focus_m=focus_m, focal_mm=focal_mm)
        (tmp / MARKER).write_text(f"spp = {spp}\nlighting = {lighting}\n", encoding="utf-8")
        tmp.chmod(0o755)  # mkdtemp's 0700 would make the light field private to its writer
        if out.exists():
            shutil.rmtree(out)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def measured_shift_px(a, b, *, axis, max_px=5):
    """How far (px, + towards larger indices along ``axis``) ``b`` is shifted against ``a``:
    the whole-pixel shift of least mean squared difference, refined by a parabola."""
    shifts = np.arange(-max_px, max_px + 1)
    m = max_px + 1
    inner = (slice(None),) * axis + (slice(m, -m),)
    cost = [np.mean((np.roll(b, -s, axis=axis) - a)[inner] ** 2) for s in shifts]
    k = int(np.argmin(cost))
    if 0 < k < len(shifts) - 1:
        c_m, c_0, c_p = cost[k - 1], cost[k], cost[k + 1]
        return float(shifts[k] + 0.5 * (c_m - c_p) / (c_m - 2 * c_0 + c_p))
    return float(shifts[k])


def check(out):
    """vrr reads the folder; the disparities vrr gives the bar (x) and the back plane (y) from
    their depths equal the shifts measured between neighbouring views."""
    import vrr

    lf = vrr.read_hci(out, depth=Path(out) / "gt_depth_lowres.pfm")
    r0, c0 = lf.centre_index
    z = lf.depth_m
    bar = np.abs(z - DEPTHS["bar"]) < 1e-3
    cols = np.flatnonzero(bar.any(axis=0))
    print(f"read by vrr: {lf.rows}×{lf.cols} views of {lf.width}×{lf.height} px, f_px "
          f"{lf.focal_px:.1f}; depth {z.min():.3f}…{z.max():.3f} m; the bar (z = "
          f"{DEPTHS['bar']} m) covers columns {cols.min()}–{cols.max()}")
    grey = lf.views.mean(axis=4)
    # x: the bar, one view to the right (moves by −d px), rows above the tilted plane
    rows, span = slice(0, lf.height // 2), slice(max(cols.min() - 8, 0), cols.max() + 9)
    dx = -measured_shift_px(grey[r0, c0][rows, span], grey[r0, c0 + 1][rows, span], axis=1)
    # y: the back plane at the top right of the frame, one view up (moves by +d px)
    rows, span = slice(0, lf.height // 5), slice(cols.max() + 8, lf.width - 4)
    dy = measured_shift_px(grey[r0, c0][rows, span], grey[r0 - 1, c0][rows, span], axis=0)
    print(f"bar at {DEPTHS['bar']} m: vrr's disparity {lf.disparity_px(DEPTHS['bar']):+.3f} px "
          f"per view step, measured shift between views {dx:+.3f} px")
    print(f"back plane at {DEPTHS['back']} m: vrr's disparity "
          f"{lf.disparity_px(DEPTHS['back']):+.3f} px per view step, measured (vertical) "
          f"{dy:+.3f} px")
    return lf, dx, dy


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--views", type=int, default=7, help="views per side, odd (default 7)")
    p.add_argument("--size", default="160x120", help="W×H px per view (default 160x120)")
    p.add_argument("--baseline-mm", type=float, default=18.0, help="view spacing, mm")
    p.add_argument("--focus-m", type=float, default=2.0, help="zero-disparity distance, m")
    p.add_argument("--spp", type=int, default=64, help="samples per pixel (default 64)")
    p.add_argument("--lighting", choices=("emissive", "ambient"), default="emissive")
    p.add_argument("--out", required=True, help="output folder (HCI layout)")
    p.add_argument("--force", action="store_true", help="replace an existing --out")
    a = p.parse_args(argv)
    try:
        size = tuple(int(v) for v in a.size.lower().replace("×", "x").split("x"))
        if len(size) != 2 or min(size) < 8:
            raise ValueError
    except ValueError:
        p.error(f"--size: give W×H in px, e.g. 160x120; got {a.size!r}")
    if a.views < 1 or a.views % 2 == 0:
        p.error(f"--views: give an odd number ≥ 1; got {a.views}")
    if not (a.baseline_mm > 0 and a.focus_m > 0 and a.spp >= 1):
        p.error("--baseline-mm, --focus-m and --spp must be > 0")
    from vrr.errors import VrrInputError

    try:
        out = render_lightfield(a.out, views=a.views, size=size, baseline_mm=a.baseline_mm,
                                focus_m=a.focus_m, spp=a.spp, lighting=a.lighting, force=a.force)
    except VrrInputError as exc:
        print(f"mitsuba_lightfield: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    check(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
