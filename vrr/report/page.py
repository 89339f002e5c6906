"""The patient report: one self-contained HTML page (figures base64-embedded, no script, no
external resource) that explains an eye to a clinician, drawn with matplotlib (units on every
axis) from :func:`vrr.report.clinic.clinical_figures`.
"""

from __future__ import annotations

import base64
import datetime
import html
import io
import math
from pathlib import Path

import numpy as np

from vrr.color import encode
from vrr.errors import VrrInputError
from vrr.files import atomic_write
from vrr.report.clinic import (
    CHART_QUALITY,
    MEANINGS,
    MTF_THRESHOLD,
    ClinicalFigures,
    clinic_step,
)


def pyplot():
    """matplotlib.pyplot on the Agg backend, or the line that says what to install."""
    try:
        import matplotlib
    except ImportError:
        raise VrrInputError('vrr report draws with matplotlib: pip install "vrr[report]"') \
            from None
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _png(fig, plt) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _img(data, alt, cls="fig") -> str:
    return f'<img class="{cls}" alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def wavefront_figure(fig_data: ClinicalFigures, plt) -> str:
    r = fig_data.map_extent_mm
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), constrained_layout=True)
    t = np.linspace(0, 2 * math.pi, 200)
    s = fig_data.summary
    for ax, key, title in ((axes[0], "total", f"total (RMS {s['rms_um']:.3f} µm)"),
                           (axes[1], "higher_order", f"higher order (RMS {s['hoa_rms_um']:.3f} "
                                                     "µm)")):
        w = fig_data.maps_um[key]
        lim = max(np.nanmax(np.abs(w)), 1e-6)
        im = ax.imshow(w, extent=(-r, r, -r, r), cmap="RdBu_r", vmin=-lim, vmax=lim)
        ax.plot(r * np.cos(t), r * np.sin(t), "k-", lw=1)
        ax.set_title(f"wavefront, {title}")
        ax.set_xlabel("x, mm (examiner's right = patient's left)")
        ax.set_ylabel("y, mm (up)")
        fig.colorbar(im, ax=ax, label="wavefront error, µm")
    return _png(fig, plt)


def strip_figure(fig_data: ClinicalFigures, plt) -> str:
    fig, axes = plt.subplots(1, len(fig_data.strip), figsize=(12, 3.0), constrained_layout=True)
    half = fig_data.strip[0][1].shape[0] // 2 * fig_data.strip_pixel_arcmin
    for ax, (d, k) in zip(axes, fig_data.strip, strict=True):
        ax.imshow(k / k.max(), extent=(-half, half, -half, half), cmap="magma", vmin=0, vmax=1)
        ax.set_title(f"{d:+.0f} D from best focus\npeak pixel {100 * k.max():.2g} % of the "
                     "light", fontsize=9)
        ax.set_xlabel("arcmin")
    axes[0].set_ylabel("arcmin")
    return _png(fig, plt)


def mtf_figure(fig_data: ClinicalFigures, plt) -> str:
    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    styles = {"diffraction limit": "k--"}
    for name, curve in fig_data.mtf.items():
        ax.plot(fig_data.mtf_cpd, curve, styles.get(name, "-"), label=name)
    ax.axvline(30, color="grey", lw=0.8)
    ax.text(30.5, 0.55, "30 c/deg: the strokes of\nlogMAR 0.0 (6/6, 20/20) letters",
            fontsize=8, va="top")
    ax.axhline(MTF_THRESHOLD, color="grey", lw=0.8, ls=":")
    ax.set_xlim(0, fig_data.mtf_cpd[-1])
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("spatial frequency, cycles/degree")
    ax.set_ylabel("modulation transfer (radial average)")
    ax.set_title(f"MTF at {fig_data.pupil_mm:g} mm, {fig_data.wavelength_nm:g} nm")
    ax.legend(loc="upper right", fontsize=8)
    return _png(fig, plt)


def chart_figure(fig_data: ClinicalFigures, view, plt) -> str:
    chart = fig_data.chart
    img = encode(np.clip(view.image, 0, 1), "srgb")
    h, w = img.shape
    fig = plt.figure(figsize=(w / 100 + 1.3, h / 100 + 0.9))
    ax = fig.add_axes((1.0 / (w / 100 + 1.3), 0.6 / (h / 100 + 0.9), (w / 100) / (w / 100 + 1.3),
                       (h / 100) / (h / 100 + 0.9)))
    half_w = w * chart.pixel_arcmin / 2
    ax.imshow(img, cmap="gray", vmin=0, vmax=1, interpolation="nearest",
              extent=(-half_w, half_w, h * chart.pixel_arcmin, 0))
    ticks, labels, last = [], [], -math.inf
    for line in chart.lines:  # a label per line, where the lines are far enough apart to read
        centre = (line.rows[0] + line.rows[1]) / 2  # px, one figure pixel each (100 dpi)
        if centre - last >= 24:
            ticks.append(centre * chart.pixel_arcmin)
            labels.append(f"{line.logmar:+.1f}")
            last = centre
    ax.set_yticks(ticks, labels)
    ax.set_ylabel("logMAR")
    ax.set_xlabel("arcmin")
    ax.set_title(view.label, fontsize=11)
    return _png(fig, plt)


def _d(value) -> str:
    """A power to 0.01 D with its sign, never "−0.00"."""
    return f"{round(value, 2) + 0.0:+.2f}"


def _refraction_rows(s) -> str:
    r, p = s["refraction"], s["paraxial_refraction"]
    rows = []
    for key, unit in (("M", "D"), ("J0", "D"), ("J45", "D"), ("sphere", "D"),
                      ("cylinder", "D")):
        rows.append(f"<tr><th>{key}</th><td>{_d(r[key])} {unit}</td>"
                    f"<td>{_d(clinic_step(r[key]))} {unit}</td><td>{_d(p[key])} {unit}</td>"
                    f"<td>{html.escape(MEANINGS[key])}</td></tr>")
    rows.append(f"<tr><th>axis</th><td>{r['axis']:.0f}°</td><td>{round(r['axis']):.0f}°</td>"
                f"<td>{p['axis']:.0f}°</td><td>{html.escape(MEANINGS['axis'])}</td></tr>")
    return "\n".join(rows)


def _quality_rows(s) -> str:
    best = s["best_focus_d"]
    items = (("RMS, total", f"{s['rms_um']:.3f} µm", "rms_um"),
             ("RMS, higher order", f"{s['hoa_rms_um']:.3f} µm", "hoa_rms_um"),
             ("Strehl ratio", f"{s['strehl']:.3f}", "strehl"),
             ("best focus", f"{best:+.2f} D (step {clinic_step(best):+.2f} D)", "best_focus_d"))
    return "\n".join(f"<tr><th>{html.escape(a)}</th><td>{html.escape(b)}</td>"
                     f"<td>{html.escape(MEANINGS[k])}</td></tr>" for a, b, k in items)


def _contrast_table(fig_data) -> str:
    head = "".join(f"<th>{html.escape(v.label)}</th>" for v in fig_data.views)
    rows = []
    for i, line in enumerate(fig_data.chart.lines):
        cells = "".join(f"<td>{v.contrast[i]:.2f}</td>" for v in fig_data.views)
        rows.append(f"<tr><th>{line.logmar:+.1f} ({line.letters})</th>{cells}</tr>")
    limits = "".join(
        f"<td>{'worse than +1.0' if v.predicted_logmar is None else f'{v.predicted_logmar:+.1f}'}"
        "</td>" for v in fig_data.views)
    acc = "".join(f"<td>{v.accommodation_d:.2f} D (residual {v.residual_defocus_d:+.2f} D)</td>"
                  for v in fig_data.views)
    return (f"<table><tr><th>logMAR (letters)</th>{head}</tr>{''.join(rows)}"
            f"<tr><th>optical limit (predicted)</th>{limits}</tr>"
            f"<tr><th>accommodation</th>{acc}</tr></table>")


_CSS = """body{font-family:sans-serif;max-width:1200px;margin:1em auto;color:#222}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #bbb;padding:3px 8px;
text-align:left;font-size:14px}img.fig{max-width:100%}img.chart{width:49%}
.note{color:#555;font-size:13px}h2{border-bottom:1px solid #ccc}"""


def report_html(fig_data: ClinicalFigures) -> str:
    """The report as one HTML document (str)."""
    plt = pyplot()
    eye, s = fig_data.eye, fig_data.summary
    age = "not given (accommodation up to 10 D)" if fig_data.age_years is None else \
        f"{fig_data.age_years:g} years (Hofstetter's average amplitude)"
    charts = "".join(_img(chart_figure(fig_data, v, plt), f"letter chart: {v.label}", "chart")
                     for v in fig_data.views)
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in
                    fig_data.notes + sorted({n for v in fig_data.views for n in v.notes}))
    measured = s["measured_pupil_mm"]
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>vrr report: {html.escape(eye.name)}</title>
<style>{_CSS}</style></head><body>
<h1>Eye report: {html.escape(Path(eye.name).name or 'unnamed eye')}
({html.escape(eye.side_label)})</h1>
<p>{html.escape(eye.name)}. Pupil {fig_data.pupil_mm:g} mm; data at
{fig_data.wavelength_nm:g} nm, measured over
{'any pupil' if measured is None else f'{measured:g} mm'}; age {html.escape(age)}. Written by vrr
on {datetime.date.today().isoformat()}.</p>
<h2>Refraction</h2>
<table><tr><th></th><th>value (0.01 D)</th><th>nearest 0.25 D step</th><th>paraxial</th>
<th>what it means</th></tr>
{_refraction_rows(s)}</table>
<p class="note">Second-order refraction (from the c₂ terms alone, as <code>vrr eye --json</code>);
the paraxial column adds the curvature of every radial order at the pupil centre. Minus-cylinder
form, axis in degrees.</p>
<table><tr><th>image quality</th><th>value</th><th>what it means</th></tr>
{_quality_rows(s)}</table>
<h2>Wavefront</h2>
{_img(wavefront_figure(fig_data, plt), "wavefront maps, total and higher order")}
<p class="note">The wavefront error over the {fig_data.pupil_mm:g} mm pupil (circle), piston and
tilt removed; red is ahead of the reference sphere, blue behind it. The higher-order map is what
glasses leave.</p>
<h2>Point spread and contrast</h2>
{_img(strip_figure(fig_data, plt), "through-focus point spread functions")}
<p class="note">How a point of light is imaged at {fig_data.wavelength_nm:g} nm with −2 … +2 D
of defocus added to the best focus ({s['best_focus_d']:+.2f} D; positive: focused in front of the
retina, as a myope sees far); each panel scaled to its own peak.</p>
{_img(mtf_figure(fig_data, plt), "radial MTF against the diffraction limit")}
<p class="note">The fraction of contrast the eye's optics pass at each detail size (radial
average over orientations, {fig_data.wavelength_nm:g} nm); the dashed line is a perfect eye with
the same pupil. Dotted: {MTF_THRESHOLD:g}, the modulation this report takes as the optical limit
for letters.</p>
<h2>Letter chart as this eye sees it</h2>
<p>Sloan-style letters drawn by vrr at logMAR +1.0 (6/60) to −0.3 (6/3), five a line, at 6 m and
at 40 cm, simulated with <code>vrr.simulate</code>: uncorrected, and wearing the best
sphero-cylindrical correction (the second-order terms removed).</p>
{charts}
<p>Letter contrast per line (the image over the line fitted as paper − depth × the printed
letters' ink; contrast = depth / paper: 0.94 printed, 0 when the letters are gone):</p>
{_contrast_table(fig_data)}
<h2>What was assumed</h2>
<ul>
<li>Pupil {fig_data.pupil_mm:g} mm; coefficients at {fig_data.wavelength_nm:g} nm (PSFs, MTF,
Strehl monochromatic there; tilt dropped; chromatic aberration of Thibos's chromatic eye for
the chart, which is grey and seen in the whole visible spectrum, CIE luminance-weighted,
<code>--quality {CHART_QUALITY}</code>).</li>
<li>Accommodation: fixating the chart, the eye accommodates to its best focus for that distance
within its amplitude ({html.escape(age)}); what it reached is in the table above.</li>
<li>Best correction: ideal spectacles at the corneal plane removing the second-order terms
(j = 3, 4, 5) at the measured pupil; worn for both distances (no reading addition).</li>
<li>Chart: paper reflectance 0.9, ink 0.05, in linear light; displayed in sRGB. Optical limit:
the finest line whose strokes (30/MAR c/deg) lie below the frequency where the radial MTF at the
residual defocus first falls under {MTF_THRESHOLD:g}. The retina and brain limit real acuity
too (typically near logMAR −0.1 to 0.0), which this does not model.</li>
<li>Conventions: docs/conventions.md (OSA Zernikes, the examiner's view, the defocus sign).</li>
</ul>
{'<h2>Notes</h2><ul>' + notes + '</ul>' if notes else ''}
</body></html>
"""


def write_report(path, fig_data: ClinicalFigures, *, force=False, inputs=()):
    """Write the report HTML atomically (replaced only with ``force``); returns the path."""
    text = report_html(fig_data)
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"), force=force,
                        inputs=inputs)


__all__ = ["pyplot", "report_html", "write_report", "wavefront_figure", "strip_figure",
           "mtf_figure", "chart_figure"]
