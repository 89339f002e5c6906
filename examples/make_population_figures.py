"""Regenerate the README's pictures of vrr cohort and vrr report (examples/figures/).

Usage (from the repository root; needs the cohort and report extras and Chromium)::

    python examples/make_population_figures.py

- ``cohort_summaries.png``: 16 Indiana virtual eyes (seed 7) see a 256 × 256 detail of the
  motorcycle (full resolution) with a 6 mm pupil, accommodation held at 1/3 D (an
  emmetrope's for 3 m): the mean, 10th and 90th percentile images side by side.
- ``cohort_contact_sheet.png``: the same eyes one by one.
- ``report_screenshot.png``: the top of ``vrr report`` for wavefronts/case_astigmat.csv at
  4 mm, age 30, as headless Chromium shows it.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

import vrr
from vrr.scenes.io import read_image, write_image

ROOT = Path(__file__).resolve().parent.parent
FIGURES = ROOT / "examples" / "figures"


def cohort(tmp: Path) -> None:
    full = vrr.load_scene("demo:motorcycle")
    crop = (slice(130, 386), slice(300, 556))  # the engine and front wheel, 256 × 256 px
    scene = vrr.scene_from_arrays(full.rgb[crop], full.depth_m[crop],
                                  pixel_pitch_rad=full.pixel_pitch_rad, encoding=full.encoding)
    # Accommodation held at 1/3 D (what an emmetrope uses for 3 m), so that each eye's own
    # refractive error shows instead of being focused away.
    settings = {"eye_options": {"pupil_mm": 6.0, "accommodation_d": 1 / 3,
                                "wavelengths_per_channel": 1},
                "render_options": {"quality": "draft"}, "method": "slices"}
    out = tmp / "cohort"
    vrr.run_cohort(scene, vrr.eye_tasks("virtual:16:7", out=out), out=out, settings=settings)
    strip = [read_image(out / f"{k}.exr")[0] for k in ("mean", "p10", "p90")]
    gap = np.ones((strip[0].shape[0], 8, 3), np.float32)
    write_image(FIGURES / "cohort_summaries.png",
                np.concatenate([strip[0], gap, strip[1], gap, strip[2]], axis=1), force=True)
    shutil.copyfile(out / "contact_sheet.png", FIGURES / "cohort_contact_sheet.png")


def report(tmp: Path) -> None:
    from skimage.transform import resize

    page = tmp / "report.html"
    eye = vrr.Eye.from_file(ROOT / "wavefronts" / "case_astigmat.csv")
    vrr.write_report(page, vrr.clinical_figures(eye, pupil_mm=4.0, age_years=30.0))
    shot = tmp / "shot.png"
    subprocess.run([shutil.which("chromium") or "chromium-browser", "--headless", "--no-sandbox",
                    "--disable-gpu", "--hide-scrollbars", "--window-size=1280,2600",
                    f"--screenshot={shot}", page.as_uri()], check=True, capture_output=True)
    pixels, _, _ = read_image(shot)  # sRGB values, as the browser drew them
    top = pixels[:2600, :, :3]
    small = resize(top, (top.shape[0] * 2 // 3, top.shape[1] * 2 // 3, 3), anti_aliasing=True)
    write_image(FIGURES / "report_screenshot.png", small.astype(np.float32), encoding="linear",
                force=True)  # stored as they are: already display-encoded


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        cohort(Path(tmp))
        if "--cohort-only" not in sys.argv:
            report(Path(tmp))
    for name in ("cohort_summaries.png", "cohort_contact_sheet.png", "report_screenshot.png"):
        print(f"wrote {(FIGURES / name).relative_to(ROOT)}")


if __name__ == "__main__":
    main()
