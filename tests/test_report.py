"""vrr report: the page opens in a real browser (headless Chromium) with every image shown and
no console error; its letter chart is drawn to size, and the simulated line at the eye's acuity
limit has lower contrast than the line above it."""

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import vrr
from vrr.cli.main import main
from vrr.report.clinic import clinic_step, clinical_figures, diffraction_mtf, radial_mtf
from vrr.report.optotypes import INK, PAPER, glyph, letter_chart
from vrr.report.page import write_report

ROOT = Path(__file__).resolve().parent.parent
#: Where the browser's screenshot is kept (ignored by git: /out/).
ARTEFACTS = ROOT / "out" / "test-artifacts"
EYE = ROOT / "wavefronts" / "case_astigmat.csv"  # plano −2.00 DC × 180 (wavefronts/README.md)

# Installed before the page's own content: records errors (script, console, failed loads) and,
# once loaded, how many images there are and how many did not decode.
PROBE = """<script>
window.__errors = [];
window.addEventListener("error", e => window.__errors.push(
    String(e.message || (e.target && (e.target.src || "").slice(0, 40)) || "error")), true);
const __error = console.error;
console.error = (...a) => { window.__errors.push(a.join(" ")); __error(...a); };
window.addEventListener("load", () => {
  const imgs = [...document.images];
  const broken = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).length;
  document.documentElement.setAttribute("data-probe", JSON.stringify(
      {images: imgs.length, broken: broken, errors: window.__errors}));
});
</script>"""


@pytest.fixture(scope="module")
def figures():
    # 1′ pixels (the report's default is 0.5′): a quarter of the pixels to simulate; the
    # smallest letters are then 2.5 px high, drawn by their area.
    return clinical_figures(vrr.Eye.from_file(EYE), pupil_mm=4.0, age_years=30.0,
                            chart_pixel_arcmin=1.0)


@pytest.fixture(scope="module")
def report(figures, tmp_path_factory):
    path = tmp_path_factory.mktemp("report") / "astigmat.html"
    write_report(path, figures)
    return path


def _browser():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    pytest.skip("headless Chromium is not installed here (Debian: apt-get install chromium; "
                ".ci/run installs it where it can)")


def _chromium(*args):
    return subprocess.run([_browser(), "--headless", "--no-sandbox", "--disable-gpu",
                           "--hide-scrollbars", *args], capture_output=True, text=True,
                          timeout=120)


def test_the_report_opens_in_chromium_with_every_image_and_no_error(report):
    text = report.read_text(encoding="utf-8")
    assert not re.search(r"""(src|href)=["'](?!data:)""", text), "an external resource"
    probe = report.with_name("probe.html")
    probe.write_text(text.replace("<head>", "<head>" + PROBE, 1), encoding="utf-8")
    res = _chromium("--virtual-time-budget=20000", "--dump-dom", probe.as_uri())
    found = re.search(r'data-probe="([^"]*)"', res.stdout)
    assert found, f"the page did not finish loading: {res.stderr[-500:]}"
    result = json.loads(found.group(1).replace("&quot;", '"'))
    # Wavefront maps, PSF strip, MTF and the four charts, every one decoded.
    assert result["images"] == text.count("<img ") == 7
    assert result["broken"] == 0 and result["errors"] == []
    ARTEFACTS.mkdir(parents=True, exist_ok=True)
    shot = ARTEFACTS / "report.png"
    shot.unlink(missing_ok=True)
    res = _chromium("--window-size=1280,4200", f"--screenshot={shot}", report.as_uri())
    assert shot.exists() and shot.stat().st_size > 50_000, res.stderr[-500:]


def test_the_probe_sees_a_broken_image(tmp_path):
    page = tmp_path / "broken.html"
    page.write_text("<!DOCTYPE html><html><head>" + PROBE + "</head><body>"
                    '<img src="data:image/png;base64,AAAA"></body></html>', encoding="utf-8")
    res = _chromium("--virtual-time-budget=5000", "--dump-dom", page.as_uri())
    result = json.loads(re.search(r'data-probe="([^"]*)"', res.stdout).group(1)
                        .replace("&quot;", '"'))
    assert result["broken"] == 1  # the check above can fail


def test_the_line_at_the_acuity_limit_has_less_contrast_than_the_line_above(figures):
    uncorrected = figures.views[0]
    assert uncorrected.distance_m == 6.0 and not uncorrected.corrected
    logmar = [line.logmar for line in figures.chart.lines]
    limit = uncorrected.predicted_logmar
    # A −2.00 DC astigmat without glasses resolves well short of 6/6, and with them better.
    assert limit is not None and 0.2 <= limit <= 0.8
    k = logmar.index(limit)
    assert uncorrected.contrast[k] < uncorrected.contrast[k - 1]
    corrected = figures.views[1]
    assert corrected.predicted_logmar < limit
    assert all(c > u for c, u in zip(corrected.contrast, uncorrected.contrast, strict=True))


def test_the_refraction_is_the_eye_commands(figures):
    s = vrr.Eye.from_file(EYE).summary(4.0)
    assert figures.summary == s
    assert clinic_step(s["refraction"]["cylinder"]) == -2.0
    assert (clinic_step(0.125), clinic_step(-0.374), clinic_step(-0.376)) == (0.25, -0.25, -0.5)


def test_letters_are_five_mar_high_and_drawn_by_area():
    chart = letter_chart(pixel_arcmin=0.5)
    top = chart.lines[0]  # logMAR 1.0: MAR 10′ = 20 px, letters 100 px high
    ink = top.ink > 0.5
    rows = np.flatnonzero(ink.any(axis=1))
    assert rows[-1] - rows[0] + 1 == 100
    # At a fractional cell (logMAR 0.2: MAR 1.585′ = 3.17 px) the ink's area is the glyphs'
    # (to the 8 × 8 sub-sampling; whole-pixel cells would miss it by 10 %).
    line = chart.lines[8]
    cell = 10**line.logmar / 0.5
    want = sum(glyph(c).sum() for c in line.letters) * cell**2
    assert line.ink.sum() == pytest.approx(want, rel=5e-3)
    assert chart.reflectance.max() == pytest.approx(PAPER) and chart.reflectance.min() == \
        pytest.approx(INK, abs=1e-6)
    assert chart.line_contrast(chart.reflectance) == pytest.approx(
        [1 - INK / PAPER] * len(chart.lines), abs=0.02)


def test_the_mtf_of_a_perfect_eye_is_the_diffraction_limit():
    eye = vrr.Eye.aberration_free(wavelength_nm=550.0)
    kernel = vrr.psf(eye, pupil_mm=3.0, wavelength_nm=550.0, pixel_arcmin=0.25, size=256,
                     integrate=False)
    f = np.linspace(0, 50, 26)
    np.testing.assert_allclose(radial_mtf(kernel, 0.25, f),
                               diffraction_mtf(f, pupil_mm=3.0, wavelength_nm=550.0), atol=0.02)


def test_the_command_refuses_before_any_work(tmp_path, capsys):
    assert main(["report", "--eye", str(EYE), "--pupil-mm", "7", "--out",
                 str(tmp_path / "r.html")]) == 2
    assert "--pupil-mm 7: larger than the pupil" in capsys.readouterr().err
    assert main(["report", "--eye", str(EYE), "--pupil-mm", "4", "--out",
                 str(tmp_path / "r.pdf")]) == 2
    assert "use a .html name" in capsys.readouterr().err
    (tmp_path / "r.html").write_text("x")
    assert main(["report", "--eye", str(EYE), "--pupil-mm", "4", "--out",
                 str(tmp_path / "r.html")]) == 2
    assert "--force" in capsys.readouterr().err
