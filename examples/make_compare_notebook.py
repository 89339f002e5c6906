"""Write examples/compare_methods.ipynb (unexecuted); run it with Jupyter or nbclient.

Usage: ``python examples/make_compare_notebook.py [--force]``. The notebook is kept as code here so
its cells are reviewed like code; tests/test_notebook.py executes the committed notebook.
"""

import argparse
import sys
from pathlib import Path

import nbformat

CELLS = [
    ("md", """# The survey's image-based methods side by side

Barsky et al.'s survey (*Camera Models and Optical Systems Used in Computer Graphics: Part II*)
describes the image-space depth-of-field methods that came before vision-realistic rendering.
vrr implements each of them behind one signature, `method(scene, optics)`, so they can be
compared on the same scene and the same optics, against a ground-truth reference renderer
(accumulation over the lens, geometric optics, with the hidden layers of a layered scene).

Scenes: the survey's Figure 4 (a focused black line in front of a defocused textured
background) and its reverse, a tilted plane, and the Middlebury motorcycle.
Figures are written as PNG to `$VRR_FIGURES` (default `examples/figures`)."""),
    ("code", """import os
from pathlib import Path

from vrr.scenes import layers as L
from vrr.methods.compare import compare, figure
from vrr.optics.eye import Eye
from vrr.optics.camera import ThinLens
from vrr.optics.eye_optics import EyeOptics
from vrr.scenes.scene import demo_scene

FIGURES = Path(os.environ.get("VRR_FIGURES", "examples/figures"))
FIGURES.mkdir(parents=True, exist_ok=True)
N = int(os.environ.get("VRR_NOTEBOOK_SIZE", "128"))      # image side, pixels
N_PUPIL = int(os.environ.get("VRR_NOTEBOOK_RAYS", "128"))  # reference lens samples
METHODS = ("slices", "potmesil", "rokita", "shinya")
camera = ThinLens(aperture_mm=8.0, focus_m=0.5)           # one optics for every method
results = {}"""),
    ("md", """## Figure 4: a focused black line in front of a defocused background

Potmesil–Chakravarty filtering spreads each pixel over its own circle of confusion, so the
blurred background leaks over the in-focus line: the line turns translucent and its border
brightens. The ray distribution buffer (Shinya) and the depth slices keep it opaque."""),
    ("code", """book = L.texture("astronaut", shape=(N, N))
fig4 = L.layered_scene([
    L.bar((N, N), depth_m=0.5, columns=(N // 2 - 3, N // 2 + 3), colour=(0.0, 0.0, 0.0)),
    L.plane(book, depth_m=2.0),
], fov_deg=10.0, name="figure 4")
results["figure4"] = r = compare(fig4, camera, methods=METHODS, n_pupil=N_PUPIL)
print(r.table())
figure(r, FIGURES / "figure4.png", title="Figure 4: focused line, defocused background",
       force=True)
line = slice(N // 2 - 3, N // 2 + 3)
print("brightest pixel of the line (0 = opaque black):",
      {m: round(float(img[:, line].max()), 3) for m, img in r.images.items()})"""),
    ("md", """## The reverse: a defocused black line in front of a focused background

A blurred foreground turns semi-transparent at its edges and shows what is behind it. Only the
reference sees the hidden part of the background; the image-space methods reconstruct it."""),
    ("code", """camera_far = ThinLens(aperture_mm=8.0, focus_m=2.0)
results["reverse"] = r = compare(fig4, camera_far, methods=METHODS, n_pupil=N_PUPIL)
print(r.table())
figure(r, FIGURES / "reverse.png", title="Reverse: defocused line, focused background",
       force=True)"""),
    ("md", """## A tilted plane

No occlusion at all: what matters is that a surface spread over many depth slices shows no
seams, and that each part is blurred by its own depth."""),
    ("code", """checker = L.texture("checkerboard", shape=(N, N))
tilted = L.layered_scene([L.tilted_plane(checker, depth_first_m=0.3, depth_last_m=3.0)],
                         fov_deg=10.0, name="tilted plane")
results["tilted"] = r = compare(tilted, camera, methods=METHODS, n_pupil=N_PUPIL)
print(r.table())
figure(r, FIGURES / "tilted.png", title="Tilted plane, 0.3–3 m", force=True)"""),
    ("md", """## The motorcycle, as a measured eye sees it

The same methods with an eye as the optics: a keratoconus-like eye (vertical coma), 4 mm pupil,
fixating 3 m. The reference renders the single visible layer of this RGB-D image, so its
occlusion edges are only approximate."""),
    ("code", """moto = demo_scene("motorcycle")
step = max(1, moto.rgb.shape[1] // (2 * N))
small = type(moto)(moto.rgb[::step, ::step], moto.depth_m[::step, ::step],
                   moto.pixel_pitch_rad * step, moto.encoding, moto.name)
eye = EyeOptics(Eye.from_file("wavefronts/case_keratoconus_like.csv"), pupil_mm=4.0,
                focus_m=3.0, monochromatic_nm=555.0)
results["motorcycle"] = r = compare(small, eye, methods=METHODS, n_pupil=N_PUPIL // 2)
print(r.table())
figure(r, FIGURES / "motorcycle.png", title="Motorcycle, keratoconus-like eye, 4 mm",
       force=True)"""),
    ("md", """## Summary

Error against the reference (RMS over the image and in a band around depth edges) and time."""),
    ("code", """for scene_name, r in results.items():
    print(f"--- {scene_name}")
    print(r.table())
opaque = results["figure4"].images["slices"][:, line].max()
leaky = results["figure4"].images["potmesil"][:, line].max()
assert leaky > opaque + 0.05, (leaky, opaque)  # Potmesil's translucent line, as in Figure 4"""),
]


def build():
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    for kind, text in CELLS:
        nb.cells.append(nbformat.v4.new_markdown_cell(text) if kind == "md"
                        else nbformat.v4.new_code_cell(text))
    return nb


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--force", action="store_true")
    args = p.parse_args(argv)
    out = Path(__file__).with_name("compare_methods.ipynb")
    if out.exists() and not args.force:
        print(f"{out}: already exists; pass --force to replace it", file=sys.stderr)
        return 2
    nbformat.write(build(), out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
