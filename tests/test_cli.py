"""The `vrr psf` and `vrr eye` command-line contract: outputs, orientation, errors, exit codes."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import without_blocking

from vrr.cli.main import main
from vrr.optics.eye import Eye
from vrr.optics.psf import psf as eye_psf

EYE = "wavefronts/isetbio_eye2.csv"

pytestmark = pytest.mark.filterwarnings("ignore::vrr.optics.psf.TruncationWarning")


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _psf_args(out, *extra):
    return ["psf", "--pupil-mm", "3", "--wavelength-nm", "550", "--pixel-arcmin", "0.5",
            "--size", "41", "--out", str(out), *extra]


def test_psf_writes_a_normalised_float64_array(tmp_path, capsys):
    out = tmp_path / "p.npy"
    code, _, err = run(capsys, *_psf_args(out, "--eye", EYE))
    assert code == 0, err
    psf = np.load(out)
    assert psf.shape == (41, 41) and psf.dtype == np.float64
    ref = eye_psf(Eye.from_file(EYE), pupil_mm=3.0, wavelength_nm=550.0, pixel_arcmin=0.5, size=41)
    np.testing.assert_allclose(psf, ref, atol=1e-15)


def test_psf_default_eye_is_aberration_free_at_555nm(tmp_path, capsys):
    a, b, c, d = (tmp_path / f"{k}.npy" for k in "abcd")
    assert run(capsys, *_psf_args(a))[0] == 0
    assert run(capsys, *_psf_args(d, "--no-lca"))[0] == 0
    args = ["psf", "--pupil-mm", "3", "--wavelength-nm", "450", "--pixel-arcmin", "0.5",
            "--size", "41"]
    assert run(capsys, *args, "--out", str(b))[0] == 0
    assert run(capsys, *args, "--no-lca", "--out", str(c))[0] == 0
    p550, p450, p450_nolca, p550_nolca = (np.load(p) for p in (a, b, c, d))
    assert p450[20, 20] < 0.5 * p450_nolca[20, 20]  # 0.86 D of chromatic defocus re 555 nm
    # 550 nm is 0.02 D from the data wavelength: nearly, but not exactly, the no-LCA PSF
    assert p550[20, 20] == pytest.approx(p550_nolca[20, 20], rel=0.02)
    assert p550[20, 20] < p550_nolca[20, 20]


def test_patient_view_reverses_rows(tmp_path, capsys):
    a, b = tmp_path / "a.npy", tmp_path / "b.npy"
    tilt = tmp_path / "tilt.csv"
    tilt.write_text("# pupil_mm: 3\n# wavelength_nm: 550\n0\n0.1\n0.05\n0\n0\n0.05\n0\n0.1\n")
    assert run(capsys, *_psf_args(a, "--eye", str(tilt), "--keep-tilt"))[0] == 0
    assert run(capsys, *_psf_args(b, "--eye", str(tilt), "--keep-tilt", "--view",
                                  "patient"))[0] == 0
    np.testing.assert_array_equal(np.load(b), np.load(a)[::-1])


def test_existing_output_needs_force_and_stays_untouched(tmp_path, capsys):
    out = tmp_path / "p.npy"
    out.write_bytes(b"precious")
    code, _, err = run(capsys, *_psf_args(out))
    assert code == 2
    assert out.read_bytes() == b"precious"
    assert err.count("\n") == 1 and "--force" in err
    assert run(capsys, *_psf_args(out, "--force"))[0] == 0
    assert np.load(out).shape == (41, 41)
    assert [p.name for p in tmp_path.iterdir()] == ["p.npy"]  # no temporary left behind


def test_never_writes_over_its_input(tmp_path, capsys):
    eye = tmp_path / "eye.npy"
    eye.write_text("0\n0\n0\n0\n0.1\n")
    code, _, err = run(capsys, *_psf_args(eye, "--eye", str(eye), "--eye-pupil-mm", "6",
                                          "--eye-wavelength-nm", "550", "--force"))
    assert code == 2 and "input" in err
    assert eye.read_text() == "0\n0\n0\n0\n0.1\n"


@pytest.mark.parametrize(("argv", "needle"), [
    (["--pupil-mm", "nan"], "--pupil-mm"),
    (["--pupil-mm", "-3"], "--pupil-mm"),
    (["--size", "0"], "--size"),
    (["--size", "ten"], "--size"),
    (["--pixel-arcmin", "inf"], "--pixel-arcmin"),
    (["--view", "sideways"], "--view"),
    (["--pupil-mm", "7", "--eye", EYE], "--pupil-mm 7"),
    (["--size", "9", "--defocus-d", "5"], "size"),
    (["--eye", "no/such/file.csv"], "no/such/file.csv"),
    (["--eye-index", "2"], "--eye"),
])
def test_user_errors_are_one_line_exit_2(tmp_path, capsys, argv, needle):
    base = {"--pupil-mm": "3", "--wavelength-nm": "550", "--pixel-arcmin": "0.5", "--size": "41"}
    extra = []
    it = iter(argv)
    for key in it:
        val = next(it)
        if key in base:
            base[key] = val
        else:
            extra += [key, val]
    args = ["psf"] + [x for kv in base.items() for x in kv] + extra
    code, out, err = run(capsys, *args, "--out", str(tmp_path / "o.npy"))
    assert code == 2
    assert err.startswith("vrr: error: ") and err.count("\n") == 1
    assert needle in err
    assert "Traceback" not in err
    assert not (tmp_path / "o.npy").exists()


def test_malformed_eye_file(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("0.1\n0.2\nbanana\n")
    code, _, err = run(capsys, "eye", str(bad), "--pupil-mm", "6", "--eye-pupil-mm", "6",
                       "--eye-wavelength-nm", "550")
    assert code == 2 and "bad.csv" in err and "line 3" in err and err.count("\n") == 1


def test_eye_json_contract(capsys):
    code, out, err = run(capsys, "eye", "wavefronts/case_myope_-3D.csv", "--pupil-mm", "6",
                         "--json")
    assert code == 0, err
    s = json.loads(out)
    for key in ("pupil_mm", "wavelength_nm", "refraction", "paraxial_refraction", "rms_um",
                "hoa_rms_um", "strehl", "best_focus_d"):
        assert key in s
    for r in (s["refraction"], s["paraxial_refraction"]):
        assert set(r) >= {"M", "J0", "J45", "sphere", "cylinder", "axis"}
    assert s["best_focus_d"] == pytest.approx(-3.0, abs=0.01)
    assert 0 < s["strehl"] < 1
    assert s["pupil_mm"] == 6 and s["wavelength_nm"] == 550


def test_eye_of_unknown_side_is_shown_so_and_never_mirrored(capsys):
    base = ["eye", EYE, "--pupil-mm", "2"]  # ISETBio's eyes record no side
    code, out, err = run(capsys, *base)
    assert code == 0, err
    assert out.splitlines()[0].startswith(f"eye           {EYE} (side unknown)")
    code, out, err = run(capsys, *base, "--json")
    assert code == 0, err
    plain = json.loads(out)
    assert plain["side"] is None
    # --eye-side OS takes the data as OS: labelled, not mirrored (J45 keeps its sign)
    code, out, err = run(capsys, *base, "--json", "--eye-side", "OS")
    assert code == 0, err
    labelled = json.loads(out)
    assert labelled["side"] == "OS" and plain["refraction"]["J45"] != 0
    assert labelled["refraction"] == plain["refraction"]


def _cli_eye(capsys, *argv):
    """What `vrr eye ... --json` says of the eye: its side and its refraction over 2 mm."""
    code, out, err = run(capsys, "eye", *argv, "--pupil-mm", "2", "--json")
    assert code == 0, err
    s = json.loads(out)
    return s["side"], s["refraction"]


def test_eye_side_mirrors_only_an_eye_of_recorded_side(capsys):
    tsv = ["wavefronts/sampleZernikeCoeffs.tsv", "--eye-index", "3", "--eye-pupil-mm", "6",
           "--eye-wavelength-nm", "550"]
    for argv in ([EYE], tsv):
        side, refraction = _cli_eye(capsys, *argv)
        labelled, same = _cli_eye(capsys, *argv, "--eye-side", "OS")
        assert (side, labelled) == (None, "OS")
        assert same == refraction  # labelled, not mirrored
    od, r_od = _cli_eye(capsys, "wavefronts/indiana_60_OD_r00.csv")
    os_, r_os = _cli_eye(capsys, "wavefronts/indiana_60_OD_r00.csv", "--eye-side", "OS")
    assert (od, os_) == ("OD", "OS")
    assert r_os["J45"] == pytest.approx(-r_od["J45"]) and r_od["J45"] != 0  # mirrored: J45 flips
    assert r_os["J0"] == pytest.approx(r_od["J0"]) and r_os["M"] == pytest.approx(r_od["M"])


def test_eye_side_help_says_an_unknown_side_is_labelled(capsys):
    assert main(["eye", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "records no side" in out and "not mirrored" in out


def test_eye_from_a_multi_eye_file(capsys):
    code, out, err = run(capsys, "eye", "wavefronts/sampleZernikeCoeffs.tsv", "--eye-index", "3",
                         "--eye-pupil-mm", "6", "--eye-wavelength-nm", "550", "--pupil-mm", "4",
                         "--json")
    assert code == 0, err
    assert json.loads(out)["pupil_mm"] == 4
    code, _, err = run(capsys, "eye", "wavefronts/sampleZernikeCoeffs.tsv", "--eye-pupil-mm", "6",
                       "--eye-wavelength-nm", "550", "--pupil-mm", "4")
    assert code == 2 and "--eye-index" in err


def test_console_script_runs_and_exits_2_without_traceback(tmp_path):
    env = dict(os.environ)
    res = subprocess.run([sys.executable, "-m", "vrr.cli", "eye", "nope.csv", "--pupil-mm", "3"],
                         capture_output=True, text=True, env=env)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr and res.stderr.count("\n") == 1


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes on this system")
def test_eye_file_that_is_a_fifo_is_refused_at_once(tmp_path, capsys):
    fifo = tmp_path / "eye.csv"
    os.mkfifo(fifo)
    box = without_blocking(lambda path: main(["eye", str(path), "--pupil-mm", "6",
                                              "--eye-pupil-mm", "6", "--eye-wavelength-nm",
                                              "550"]), fifo)
    _, err = capsys.readouterr()
    assert box["result"] == 2 and err.count("\n") == 1 and "FIFO" in err and str(fifo) in err


def test_eye_bare_list_over_the_cap_is_one_line_exit_2(tmp_path, capsys):
    big = tmp_path / "big.txt"
    big.write_text("0\n" * 10_001)
    code, _, err = run(capsys, "eye", str(big), "--pupil-mm", "6", "--eye-pupil-mm", "6",
                       "--eye-wavelength-nm", "550")
    assert code == 2 and err.count("\n") == 1
    assert "10001 coefficients" in err and "cap of 10000" in err
