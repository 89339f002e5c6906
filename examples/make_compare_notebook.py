"""Write examples/compare_methods.ipynb (unexecuted); run it with Jupyter or nbclient.

Usage::

    python examples/make_compare_notebook.py --force      # rewrite the notebook from CELLS
    python examples/make_compare_notebook.py --figures    # rewrite examples/figures/*.png

The notebook is kept as code here so its cells are reviewed like code, and it is committed
without outputs (nothing in it changes from run to run); tests/test_notebook.py checks that the
committed notebook is what this script writes, and executes it. Needs nbformat; ``--figures``
also nbclient, ipykernel and matplotlib (``pip install -e ".[notebook]"``).

The notebook reads these environment variables:

``VRR_ROOT``
    The vrr checkout (it reads ``wavefronts/`` there). Default: the first folder holding
    ``wavefronts/`` and ``pyproject.toml``, going up from the working directory, else the
    checkout ``vrr`` was imported from. Paths never depend on the working directory otherwise.
``VRR_FIGURES``
    The folder the PNG figures are written to. Default: ``<tmp>/vrr-compare-figures``
    (``tempfile.gettempdir()``), outside the repository, so a run leaves ``git status`` as it
    was.
``VRR_WRITE_FIGURES=1``
    Write the figures to the tracked ``examples/figures/`` instead, replacing them (what
    ``--figures`` does, at the default sizes). Not together with ``VRR_FIGURES``.
``VRR_NOTEBOOK_SIZE``, ``VRR_NOTEBOOK_RAYS``
    Image side in pixels (default 128) and the reference's lens samples (default 128); the tests
    use 64 and 48.
"""

import argparse
import os
import sys
from pathlib import Path

import nbformat

HERE = Path(__file__).resolve().parent
NOTEBOOK = HERE / "compare_methods.ipynb"

CELLS = [
    ("md", """# The survey's image-based methods side by side

Barsky et al.'s survey (*Camera Models and Optical Systems Used in Computer Graphics: Part II*)
describes the image-space depth-of-field methods that came before vision-realistic rendering.
vrr implements each of them behind one signature, `method(scene, optics)`, so they can be
compared on the same scene and the same optics, against a ground-truth reference renderer
(accumulation over the lens, geometric optics, with the hidden layers of a layered scene).

Scenes: the survey's Figure 4 (a focused black line in front of a defocused textured
background) and its reverse, a tilted plane, and the Middlebury motorcycle.

The notebook runs from any working directory. It finds the vrr checkout from `$VRR_ROOT`, else
by going up from the working directory to the folder holding `wavefronts/` and
`pyproject.toml`, else where `vrr` was imported from. Figures are written as PNG to
`$VRR_FIGURES`, by default a folder in the system's temporary directory (printed below), so
running it leaves the repository as it was; `VRR_WRITE_FIGURES=1` replaces the tracked
`examples/figures/` instead. `$VRR_NOTEBOOK_SIZE` and `$VRR_NOTEBOOK_RAYS` set the image side
and the reference's lens samples (default 128 each)."""),
    ("code", """import os
import tempfile
from pathlib import Path

import vrr
from vrr.methods.compare import figure
from vrr.scenes import layers as L


def repo_root():
    \"\"\"The vrr checkout: $VRR_ROOT, else the first folder up from the working directory
    holding wavefronts/ and pyproject.toml, else the checkout vrr was imported from.\"\"\"
    if os.environ.get("VRR_ROOT"):
        candidates = [Path(os.environ["VRR_ROOT"]).expanduser().resolve()]
    else:
        here = Path.cwd().resolve()
        candidates = [here, *here.parents, Path(vrr.__file__).resolve().parent.parent]
    for folder in candidates:
        if (folder / "wavefronts").is_dir() and (folder / "pyproject.toml").is_file():
            return folder
    raise FileNotFoundError(
        f"no vrr checkout (a folder holding wavefronts/ and pyproject.toml) in "
        f"{[str(c) for c in candidates]}; set VRR_ROOT to the repository")


def figures_folder(root):
    \"\"\"$VRR_FIGURES, else examples/figures if VRR_WRITE_FIGURES=1, else a temporary folder.\"\"\"
    chosen, tracked = os.environ.get("VRR_FIGURES"), os.environ.get("VRR_WRITE_FIGURES") == "1"
    if chosen and tracked:
        raise ValueError("set VRR_FIGURES or VRR_WRITE_FIGURES=1, not both")
    if chosen:
        return Path(chosen).expanduser().resolve()
    if tracked:
        return root / "examples" / "figures"  # the committed figures, replaced
    return Path(tempfile.gettempdir()) / "vrr-compare-figures"


ROOT = repo_root()
FIGURES = figures_folder(ROOT)
FIGURES.mkdir(parents=True, exist_ok=True)
N = int(os.environ.get("VRR_NOTEBOOK_SIZE", "128"))      # image side, pixels
N_PUPIL = int(os.environ.get("VRR_NOTEBOOK_RAYS", "128"))  # reference lens samples
METHODS = ("slices", "potmesil", "rokita", "shinya")
camera = vrr.ThinLens(aperture_mm=8.0, focus_m=0.5)       # one optics for every method
results = {}
print("repository:", ROOT)
print("figures:   ", FIGURES)"""),
    ("md", """## Figure 4: a focused black line in front of a defocused background

Potmesil–Chakravarty filtering spreads each pixel over its own circle of confusion, so the
blurred background leaks over the in-focus line: the line turns translucent and its border
brightens. The ray distribution buffer (Shinya) and the depth slices keep it opaque."""),
    ("code", """book = L.texture("astronaut", shape=(N, N))
fig4 = vrr.layered_scene([
    L.bar((N, N), depth_m=0.5, columns=(N // 2 - 3, N // 2 + 3), colour=(0.0, 0.0, 0.0)),
    L.plane(book, depth_m=2.0),
], fov_deg=10.0, name="figure 4")
results["figure4"] = r = vrr.compare(fig4, camera, methods=METHODS, n_pupil=N_PUPIL)
print(r.table())
figure(r, FIGURES / "figure4.png", title="Figure 4: focused line, defocused background",
       force=True)
line = slice(N // 2 - 3, N // 2 + 3)
print("brightest pixel of the line (0 = opaque black):",
      {m: round(float(img[:, line].max()), 3) for m, img in r.images.items()})"""),
    ("md", """## The reverse: a defocused black line in front of a focused background

A blurred foreground turns semi-transparent at its edges and shows what is behind it. Only the
reference sees the hidden part of the background; the image-space methods reconstruct it."""),
    ("code", """camera_far = vrr.ThinLens(aperture_mm=8.0, focus_m=2.0)
results["reverse"] = r = vrr.compare(fig4, camera_far, methods=METHODS, n_pupil=N_PUPIL)
print(r.table())
figure(r, FIGURES / "reverse.png", title="Reverse: defocused line, focused background",
       force=True)"""),
    ("md", """## A tilted plane

No occlusion at all: what matters is that a surface spread over many depth slices shows no
seams, and that each part is blurred by its own depth."""),
    ("code", """checker = L.texture("checkerboard", shape=(N, N))
tilted = vrr.layered_scene([L.tilted_plane(checker, depth_first_m=0.3, depth_last_m=3.0)],
                           fov_deg=10.0, name="tilted plane")
results["tilted"] = r = vrr.compare(tilted, camera, methods=METHODS, n_pupil=N_PUPIL)
print(r.table())
figure(r, FIGURES / "tilted.png", title="Tilted plane, 0.3–3 m", force=True)"""),
    ("md", """## The motorcycle, as a measured eye sees it

The same methods with an eye as the optics: a keratoconus-like eye (vertical coma), 4 mm pupil,
fixating 3 m. The scene is resized to `2 N` pixels across (`Scene.resized`: anti-aliased colour,
nearest-pixel depth, the same field of view). The reference renders the single visible layer of
this RGB-D image, so its occlusion edges are only approximate."""),
    ("code", """moto = vrr.load_scene("demo:motorcycle").resized(width=2 * N)
eye = vrr.EyeOptics(vrr.Eye.from_file(ROOT / "wavefronts" / "case_keratoconus_like.csv"),
                    pupil_mm=4.0, focus_m=3.0, monochromatic_nm=555.0)
results["motorcycle"] = r = vrr.compare(moto, eye, methods=METHODS, n_pupil=N_PUPIL // 2)
print(r.table())
figure(r, FIGURES / "motorcycle.png", title="Motorcycle, keratoconus-like eye, 4 mm",
       force=True)"""),
    ("md", """## Light fields: the survey's second family

A light field holds the rays that one RGB-D image lacks: what lies behind an occluder's blurred
edge. The scene below (a red bar at 0.6 m in front of a textured plane at 2.5 m) becomes a light
field of 7 × 7 exact views, 6 mm apart, with zero disparity at 1.2 m
(`vrr.lightfield_from_layers`): the bar moves 1.8 px between neighbouring views, the plane 1 px,
so plain interpolation between views shows ghosts. The same light field is then refocused after
capture (Isaksen et al.'s reparameterised light field), looked at from new positions
(Levoy–Hanrahan, the lumigraph), and looked through by a measured eye."""),
    ("code", """import numpy as np

from vrr.lightfield.synthetic import layered_lens_image, layered_view
from vrr.methods.compare import edge_band, errors, pyplot
from vrr.methods.reference import render_reference

plt = pyplot()
duo = vrr.layered_scene([
    L.bar((N, N), depth_m=0.6, columns=(N // 2 - N // 10, N // 2 + N // 10),
          colour=(0.9, 0.2, 0.1)),
    L.plane(L.texture("astronaut", shape=(N, N)), depth_m=2.5),
], fov_deg=10.0, name="bar and plane")
lf = vrr.lightfield_from_layers(duo, views=7, baseline_mm=6.0, focus_distance_m=1.2)
print(lf.describe())


def show(images, titles, path, suptitle):
    fig, axes = plt.subplots(1, len(images), figsize=(2.6 * len(images), 2.9))
    for ax, img, title in zip(np.atleast_1d(axes), images, titles, strict=True):
        ax.imshow(np.clip(img, 0, 1) ** (1 / 2.2))
        ax.set_title(title, fontsize=8)
        ax.axis("off")
    fig.suptitle(suptitle, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)"""),
    ("md", """### Refocus sweep and aperture sweep

Focus and depth of field chosen after capture: a 24 mm disc aperture focused at the bar, between,
and at the plane; then the plane in focus through 0 (the centre view), 12 and 24 mm. Plain
shift-and-add of the views inside the aperture is shown beside it. Each is
scored against the exact thin-lens image of the layers (dense exact views over the aperture)."""),
    ("code", """sweep = {}
for focus in (0.6, 1.2, 2.5):
    img = vrr.refocus(lf, focus_m=focus, aperture_mm=24.0)
    plain = vrr.shift_and_add(lf, focus_m=focus, aperture_mm=24.0, aperture="disc")
    exact = layered_lens_image(duo, focus_m=focus, aperture_mm=24.0, samples=21)
    sweep[f"focus {focus} m"] = (img, errors(img, exact)["psnr_db"],
                                 errors(plain, exact)["psnr_db"])
show([v[0] for v in sweep.values()], [f"{k}: {v[1]:.1f} dB" for k, v in sweep.items()],
     FIGURES / "lightfield_refocus.png", "Refocus sweep, 24 mm aperture (PSNR vs exact lens)")
show([plain, img, exact], ["shift-and-add", "Isaksen, aperture filled", "exact thin lens"],
     FIGURES / "lightfield_ghosts.png", "Focused at 2.5 m: the bar's ghosts and their fill")
apertures = {a: vrr.refocus(lf, focus_m=2.5, aperture_mm=a) if a else lf.centre_view
             for a in (0.0, 12.0, 24.0)}
show(list(apertures.values()), [f"aperture {a:g} mm" for a in apertures],
     FIGURES / "lightfield_aperture.png", "Aperture sweep, focused at 2.5 m")
for k, (_, db, plain_db) in sweep.items():
    print(f"{k}: {db:.1f} dB against the exact thin lens "
          f"(plain shift-and-add {plain_db:.1f} dB)")"""),
    ("md", """### New views, with and without depth

A camera 3 mm left of and 2 mm above the centre view, between the data cameras: bilinear
interpolation of the four nearest views, Levoy–Hanrahan's quadrilinear interpolation, and the
lumigraph with the given depth and with depth it estimates from the light field itself."""),
    ("code", """x, y = -3.0, 2.0
truth = layered_view(duo, x_mm=x, y_mm=y, focus_distance_m=1.2)
estimated = vrr.estimate_depth(lf)
views = {
    "bilinear": vrr.bilinear_view(lf, x_mm=x, y_mm=y),
    "Levoy–Hanrahan": vrr.levoy_view(lf, x_mm=x, y_mm=y),
    "lumigraph, given depth": vrr.lumigraph_view(lf, x_mm=x, y_mm=y),
    "lumigraph, estimated": vrr.lumigraph_view(lf, x_mm=x, y_mm=y, depth_m=estimated),
}
scores = {k: errors(v, truth)["psnr_db"] for k, v in views.items()}
show([truth, *views.values()], ["exact", *[f"{k}: {s:.1f} dB" for k, s in scores.items()]],
     FIGURES / "lightfield_views.png", f"A new view at ({x:g}, {y:g}) mm")
for k, s in scores.items():
    print(f"{k}: {s:.1f} dB")"""),
    ("md", """### A measured eye looking through the light field

The −3 D myope of the README, corrected, 5 mm pupil, fixating the plane at 2.5 m, looks past
the blurred bar (a light field of 5 × 5 views 1.5 mm apart covers the pupil): through the light
field (`vrr.see_through`, every pupil point its own view, occlusion-correct by construction)
beside slicing the centre view with its depth (`vrr.simulate`), both against `vrr.reference` on
the layers. Through the bar's blurred edges the pupil sees background that the centre view
lacks: slicing must guess it, the light field has it."""),
    ("code", """myope = vrr.Eye.from_file(ROOT / "wavefronts" / "case_myope_-3D.csv")
kw = dict(pupil_mm=5.0, focus_m=2.5, correct=True, monochromatic_nm=555.0)
lf_eye = vrr.lightfield_from_layers(duo, views=5, baseline_mm=1.5, focus_distance_m=2.5)
truth = render_reference(duo, myope, n_pupil=N_PUPIL, **kw)
through = vrr.see_through(lf_eye, myope, n_pupil=N_PUPIL, **kw)
flat = duo.flatten()
sliced = vrr.simulate(flat, myope, **kw)
band = edge_band(flat.depth_m, width_px=4)
eye_scores = {name: errors(img, truth, band=band)
              for name, img in (("through the light field", through), ("slicing", sliced))}
show([truth, through, sliced],
     ["reference", *[f"{k}: {v['psnr_db']:.1f} dB" for k, v in eye_scores.items()]],
     FIGURES / "lightfield_eye.png", "−3 D myope corrected, 5 mm, focused at 2.5 m")
for name, e in eye_scores.items():
    print(f"{name}: {e['psnr_db']:.1f} dB overall, edge-band RMSE {e['band_rms']:.4f}")"""),
    ("md", """## Summary

Error against the reference (RMS over the image and in a band around depth edges) and time."""),
    ("code", """for scene_name, r in results.items():
    print(f"--- {scene_name}")
    print(r.table())
print("figures written to", FIGURES)
opaque = results["figure4"].images["slices"][:, line].max()
leaky = results["figure4"].images["potmesil"][:, line].max()
assert leaky > opaque + 0.05, (leaky, opaque)  # Potmesil's translucent line, as in Figure 4
# the light field holds what the bar hides: closer to the reference at its edges than slicing
edges = {k: e["band_rms"] for k, e in eye_scores.items()}
assert edges["through the light field"] < edges["slicing"], edges"""),
]


def build():
    """The notebook, unexecuted, with fixed cell ids (regenerating it changes nothing)."""
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    for i, (kind, text) in enumerate(CELLS):
        new = nbformat.v4.new_markdown_cell if kind == "md" else nbformat.v4.new_code_cell
        nb.cells.append(new(text, id=f"cell-{i:02d}"))
    return nb


def write_figures(nb):
    """Execute ``nb`` (outputs not kept) at the default sizes, replacing examples/figures/."""
    import nbclient  # only needed here

    env = {k: v for k, v in os.environ.items()
           if k not in ("VRR_FIGURES", "VRR_NOTEBOOK_SIZE", "VRR_NOTEBOOK_RAYS")}
    env.update(VRR_WRITE_FIGURES="1", VRR_ROOT=str(HERE.parent),
               # the kernel imports vrr from this checkout
               PYTHONPATH=os.pathsep.join(filter(None, [str(HERE.parent),
                                                        os.environ.get("PYTHONPATH")])))
    saved = dict(os.environ)
    os.environ.clear()
    os.environ.update(env)  # the kernel inherits this process's environment
    try:
        nbclient.NotebookClient(nb, timeout=1800, kernel_name="python3",
                                resources={"metadata": {"path": str(HERE)}}).execute()
    finally:
        os.environ.clear()
        os.environ.update(saved)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--output", type=Path, default=NOTEBOOK,
                   help=f"where to write the notebook (default {NOTEBOOK})")
    p.add_argument("--force", action="store_true", help="replace an existing notebook")
    p.add_argument("--figures", action="store_true",
                   help="also execute it and replace the tracked examples/figures/*.png")
    args = p.parse_args(argv)
    nb = build()
    if args.output.exists() and not args.force:
        if not args.figures:
            print(f"{args.output}: already exists; pass --force to replace it", file=sys.stderr)
            return 2
    else:
        nbformat.write(nb, args.output)
        print(f"wrote {args.output}")
    if args.figures:
        write_figures(nb)
        print(f"wrote {HERE / 'figures'}/*.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
