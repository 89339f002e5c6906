"""Kernel banks kept between renders: in the API (a held KernelBank) and on disk (the CLI's cache).

The oracle is the bank computed afresh: a kept or stored kernel must equal it exactly, a damaged
entry must never be used, and the entry's key must change with everything the kernels depend on
(and not with what they do not: the accommodation).
"""

import math
import re

import numpy as np
import pytest

from vrr.cli.main import main
from vrr.errors import VrrInputError
from vrr.methods.slices import simulate
from vrr.optics import bank_cache
from vrr.optics.bank_cache import BankStore, StoredKernelBank, bank_identity, identity_key
from vrr.optics.eye import Eye
from vrr.optics.eye_optics import EyeOptics
from vrr.optics.psf import KernelBank
from vrr.scenes.io import read_image, write_image
from vrr.scenes.scene import scene_from_arrays

EYE = Eye.from_file("wavefronts/isetbio_eye2.csv")
ARCMIN = math.pi / 10800


def _bank(**kw):
    opts = dict(pupil_mm=3.0, pixel_arcmin=2.0, weights=[[0.5, 0.5]],
                wavelengths_nm=[500.0, 600.0])
    opts.update(kw)
    return KernelBank(kw.pop("eye", EYE), **{k: v for k, v in opts.items() if k != "eye"})


class NeverComputes(KernelBank):
    """A bank that fails if asked to compute a kernel: what a stored entry must make unneeded."""

    def kernels(self, defocus_d):
        raise AssertionError(f"computed the kernels at {defocus_d} D")


def _never(**kw):
    opts = dict(pupil_mm=3.0, pixel_arcmin=2.0, weights=[[0.5, 0.5]],
                wavelengths_nm=[500.0, 600.0])
    opts.update(kw)
    return NeverComputes(EYE, **opts)


def test_stored_kernels_are_the_computed_ones_and_are_not_computed_again(tmp_path):
    store = BankStore(tmp_path)
    first = StoredKernelBank(_bank(), store)
    made = {d: first.kernels(d) for d in (0.0, -0.5)}
    assert first.save() is not None and len(store.entries()) == 1
    again = StoredKernelBank(_never(), BankStore(tmp_path))
    fresh = _bank()
    for d, k in made.items():
        np.testing.assert_array_equal(again.kernels(d), fresh.kernels(d))
        np.testing.assert_array_equal(again(d, 0), k[0])
    assert again.served == {0.0, -0.5} and not again.computed
    assert again.save() is None  # nothing new to write


def test_a_corrupt_entry_is_rebuilt_never_used(tmp_path):
    store = BankStore(tmp_path)
    first = StoredKernelBank(_bank(), store)
    good = first.kernels(0.25).copy()
    path = first.save()
    # 1. a kernel changed in place, the rest intact: the checksum catches it
    with np.load(path) as z:
        payload = {k: z[k] for k in z.files}
    payload["k0"] = payload["k0"] * np.float32(1.5)
    np.savez(path, **payload)
    second = StoredKernelBank(_bank(), BankStore(tmp_path))
    np.testing.assert_array_equal(second.kernels(0.25), good)  # recomputed, right
    assert 0.25 in second.computed and not second.served
    assert any("checksum" in n for n in second.store.notes) and not path.exists()
    second.save()
    # 2. a truncated file (a killed writer on a file system without atomic rename)
    path.write_bytes(path.read_bytes()[:100])
    third = StoredKernelBank(_bank(), BankStore(tmp_path))
    np.testing.assert_array_equal(third.kernels(0.25), good)
    assert not third.served and any("unusable" in n for n in third.store.notes)
    # 3. rebuilt: the entry written after it is whole again
    third.save()
    fourth = StoredKernelBank(_never(), BankStore(tmp_path))
    np.testing.assert_array_equal(fourth.kernels(0.25), good)


def test_the_key_changes_with_every_input_and_not_with_the_accommodation(monkeypatch):
    base = identity_key(bank_identity(_bank()))
    variants = {
        "eye": _bank(eye=Eye.from_file("wavefronts/isetbio_eye3.csv")),
        "pupil": _bank(pupil_mm=2.5),
        "pitch": _bank(pixel_arcmin=2.5),
        "wavelengths": _bank(wavelengths_nm=[500.0, 610.0]),
        "weights": _bank(weights=[[0.4, 0.6]]),
        "lca": _bank(lca=False),
        "tilt": _bank(keep_tilt=True),
        "sce": _bank(sce=True),
        "precision": _bank(precision="double"),
    }
    variants["aliasing"] = _bank()
    variants["aliasing"].bank.aliasing = "bounded"  # KernelBanks use 'kernel' (psf.py)
    keys = {name: identity_key(bank_identity(b)) for name, b in variants.items()}
    assert base not in keys.values() and len(set(keys.values())) == len(keys)
    monkeypatch.setattr(bank_cache, "code_digest", lambda: "other code")
    assert identity_key(bank_identity(_bank())) != base  # the PSF code changed: stale
    monkeypatch.undo()
    # the kernels of a slice depend on its ΔD, not on where the eye focuses
    near = EyeOptics(EYE, pupil_mm=3.0, accommodation_d=2.0)
    far = EyeOptics(EYE, pupil_mm=3.0, accommodation_d=0.5)
    pitch = 2 * ARCMIN
    assert (identity_key(bank_identity(near.kernel_bank(pitch, channels=3)))
            == identity_key(bank_identity(far.kernel_bank(pitch, channels=3))))


def test_the_store_stays_within_its_bound(tmp_path):
    store = BankStore(tmp_path, max_bytes=10**9)
    paths = []
    for w in (500.0, 520.0, 540.0):
        b = StoredKernelBank(_bank(wavelengths_nm=[w, 600.0]), store)
        b.kernels(0.0)
        paths.append(b.save())
    one = paths[0].stat().st_size
    store.max_bytes = int(2.5 * one)
    store.trim()
    assert [p.exists() for p in paths] == [False, True, True]  # the least recently used went


def test_a_held_bank_serves_a_render_with_another_focus():
    rng = np.random.default_rng(3)
    rgb = rng.uniform(0.1, 0.9, (24, 28, 3)).astype(np.float32)
    depth = np.where(np.arange(28)[None, :] < 14, 0.5, 2.0) * np.ones((24, 1), np.float32)
    s = scene_from_arrays(rgb, depth.astype(np.float32), pixel_pitch_rad=2 * ARCMIN)
    kw = dict(pupil_mm=3.0, monochromatic_nm=550.0)
    first = EyeOptics(EYE, accommodation_d=1.0, **kw)
    simulate(s, first)
    held = first.kernel_bank(s.pixel_pitch_rad, channels=3)
    other = EyeOptics(EYE, accommodation_d=1.5, **kw)
    np.testing.assert_array_equal(simulate(s, other, kernel_bank=held),
                                  simulate(s, EyeOptics(EYE, accommodation_d=1.5, **kw)))
    assert other.kernel_bank(s.pixel_pitch_rad, channels=3) is held
    with pytest.raises(VrrInputError, match="kernel_bank.*pupil_mm"):
        simulate(s, EyeOptics(EYE, accommodation_d=1.0, pupil_mm=2.5, monochromatic_nm=550.0),
                 kernel_bank=held)


def test_cli_second_run_reads_the_cache_and_no_cache_bypasses_it(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("VRR_CACHE_DIR", str(folder))
    rgb, depth = tmp_path / "rgb.png", tmp_path / "d.npy"
    write_image(rgb, np.random.default_rng(1).uniform(0, 1, (20, 24, 3)).astype(np.float32))
    np.save(depth, np.where(np.arange(24)[None, :] < 12, 0.6, 1.5) * np.ones((20, 1)))
    args = ["simulate", "--scene", str(rgb), "--depth", str(depth), "--fov-deg", "1",
            "--eye", "wavefronts/isetbio_eye2.csv", "--pupil-mm", "3", "--accommodation-d",
            "1", "--monochromatic-nm", "550", "--quiet", "--explain", "--force"]
    assert main([*args, "--no-cache", "--out", str(tmp_path / "a.png")]) == 0
    assert not folder.exists()
    assert main([*args, "--out", str(tmp_path / "b.png")]) == 0
    assert main([*args, "--out", str(tmp_path / "c.png")]) == 0
    err = capsys.readouterr().err
    cold, warm = re.findall(r"kernel cache: (\d+) of (\d+) slices' kernels from [^,\n]*(.*)", err)
    assert cold[0] == "0" and cold[2] == f", {cold[1]} computed"  # the first run computes all
    assert warm[0] == warm[1] != "0" and warm[2] == ""  # the second reads all
    assert len(list(folder.glob("*.npz"))) == 1
    a, b, c = (read_image(tmp_path / f"{n}.png")[0] for n in "abc")
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(b, c)
