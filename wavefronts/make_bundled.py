"""Regenerate the bundled eyes in wavefronts/ (and vrr/data's ρ table) from the shared data sets.

Usage (from the repository root)::

    python wavefronts/make_bundled.py [--shared ../shared/data] [--force]

It reads the Indiana Aberration Study files (``thibos_ias/``) and ISETBio's data files
(``isetbio/``) and writes vrr-eye CSV files plus a few verbatim copies; see wavefronts/README.md
for what each file is. Existing files are replaced only with ``--force``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vrr.errors import VrrInputError
from vrr.files import atomic_write
from vrr.wavefront.coefficients import CoefficientRecord, read_coefficients, write_eye_csv

REPO = Path(__file__).resolve().parent.parent
OUT = REPO / "wavefronts"

IAS_CITATION = ("Thibos, Hong, Bradley & Cheng 2002, Statistical variation of aberration structure "
                "and image quality in a normal population of healthy eyes, JOSA A 19:2329-2348 "
                "(Indiana Aberration Study)")
IAS_TERMS = "research use only; see LICENSE-IAS.txt"
ASSUMED_550 = ("550 nm assumed: the source file does not record the wavelength; ISETBio treats "
               "these coefficients as 550 nm")

#: Indiana eyes bundled: rows 0-4 (0-based, after the # header) of the 6.0 mm OD and OS files
#: (the files pair fellow eyes by row), and rows 0-1 of the OD files at 3.0 and 4.5 mm too.
IAS_ROWS_60 = range(5)
IAS_ROWS_SMALL = range(2)
IAS_SAMPLE_ROWS = 5  # eyes in the verbatim multi-eye sample (the same rows 0-4)


def _copy(src: Path, dst: Path, *, force: bool, prefix: str = "", suffix: str = "") -> None:
    data = prefix.encode("utf-8") + src.read_bytes() + suffix.encode("utf-8")
    atomic_write(dst, lambda tmp: tmp.write_bytes(data), force=force, inputs=[src])
    print(f"wrote {dst.relative_to(REPO)}")


def _write(record: CoefficientRecord, dst: Path, *, force: bool) -> None:
    write_eye_csv(dst, record, force=force)
    print(f"wrote {dst.relative_to(REPO)}")


def _eye(src: Path, index: int, **fields) -> CoefficientRecord:
    """Eye ``index`` of a multi-eye source file, with the given fields and meta."""
    coeffs = read_coefficients(src, eye_index=index).coefficients_um
    return CoefficientRecord(coefficients_um=coeffs, **fields)


def indiana(shared: Path, *, force: bool) -> None:
    ias = shared / "thibos_ias"
    for pupil, sides, rows in (("60", ("OD", "OS"), IAS_ROWS_60), ("30", ("OD",), IAS_ROWS_SMALL),
                               ("45", ("OD",), IAS_ROWS_SMALL)):
        pupil_mm = int(pupil) / 10
        for side in sides:
            src = ias / f"IASstats{pupil}_{side}.csv"
            for row in rows:
                meta = {"provenance": f"{IAS_CITATION}; {src.name} row {row} (0-based, after "
                                      f"the # header line); {IAS_TERMS}",
                        "wavelength_note": ASSUMED_550,
                        "orientation": f"{side} as stored (not mirrored)"}
                record = _eye(src, row, pupil_mm=pupil_mm, wavelength_nm=550.0, side=side,
                              meta=meta)
                _write(record, OUT / f"indiana_{pupil}_{side}_r{row:02d}.csv", force=force)
    src = ias / "IASstats60_OD.csv"
    head = src.read_text(encoding="utf-8").splitlines(keepends=True)[:1 + IAS_SAMPLE_ROWS]
    sample = "".join(head).encode("utf-8")
    dst = OUT / "indiana_60_OD_sample.csv"
    atomic_write(dst, lambda tmp: tmp.write_bytes(sample), force=force, inputs=[src])
    print(f"wrote {dst.relative_to(REPO)}")
    _copy(ias / "LICENSE-NOTE.txt", OUT / "LICENSE-IAS.txt", force=force, prefix=(
        "Terms for the Indiana Aberration Study eyes in this folder (indiana_*.csv), as "
        "distributed with\nthe data (LICENSE-NOTE.txt, verbatim below). Cite: "
        f"{IAS_CITATION}.\n\n"), suffix="\n")


def isetbio(shared: Path, *, force: bool) -> None:
    src = shared / "isetbio"
    sample = src / "sampleZernikeCoeffs.tsv"
    _copy(sample, OUT / "sampleZernikeCoeffs.tsv", force=force)
    n_eyes = len(sample.read_text(encoding="utf-8").splitlines()[0].split())
    for k in range(n_eyes):
        meta = {"provenance": "ISETBio sampleZernikeCoeffs (9 subjects measured by Heidi Hofer), "
                              f"column {k} (0-based); piston, tilt and defocus (j = 0, 1, 2, 4) "
                              "are set to 0 in the source",
                "wavelength_note": ASSUMED_550}
        record = _eye(sample, k, pupil_mm=6.0, wavelength_nm=550.0, side=None, meta=meta)
        _write(record, OUT / f"isetbio_eye{k}.csv", force=force)
    observer = src / "autrusseauStandardObserver.tsv"
    meta = {"provenance": "Autrusseau, Thibos & Shevell 2011, Chromatic and wavefront aberrations: "
                          "L-, M- and S-cone stimulation with typical and extreme retinal image "
                          "quality, Vision Research 51:2282-2294, Table 1 (standard observer); "
                          "via ISETBio autrusseauStandardObserver.tsv",
            "wavelength_note": "570 nm: the standard observer is in focus at 570 nm"}
    record = _eye(observer, 0, pupil_mm=6.0, wavelength_nm=570.0, side=None, meta=meta)
    _write(record, OUT / "autrusseau_standard_observer.csv", force=force)
    rho = src / "BerendschotEtAl2001_SCE_rho.tsv"
    lines = rho.read_text(encoding="utf-8").splitlines(keepends=True)
    header = ("# Stiles-Crawford peakedness rho (mm^-2; efficiency eta = 10^(-rho r^2), r in mm "
              "from the\n# SCE peak) against wavelength (nm). Berendschot, van de Kraats & van "
              "Norren 2001, Wavelength\n# dependence of the Stiles-Crawford effect explained by "
              "perception of backscattered light from\n# the choroid, JOSA A 18:1445-1451; "
              "digitised, via ISETBio BerendschotEtAl2001_SCE_rho.tsv.\n"
              "wavelength_nm\trho_per_mm2\n")
    data = (header + "".join(lines[1:])).encode("utf-8")
    dst = REPO / "vrr" / "data" / "berendschot2001_sce_rho.tsv"
    atomic_write(dst, lambda tmp: tmp.write_bytes(data), force=force, inputs=[rho])
    print(f"wrote {dst.relative_to(REPO)}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=REPO.parent / "shared" / "data",
                        help="the shared data folder (default: ../shared/data beside the repo)")
    parser.add_argument("--force", action="store_true", help="replace existing files")
    args = parser.parse_args(argv)
    try:
        indiana(args.shared, force=args.force)
        isetbio(args.shared, force=args.force)
    except (VrrInputError, FileNotFoundError) as exc:
        print(f"make_bundled: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
