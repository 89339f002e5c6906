"""Kernel banks kept on disk, so that a second render with the same eye skips its PSFs.

A :class:`~vrr.optics.psf.KernelBank`'s kernels depend on the eye's coefficients at each
wavelength (chromatic defocus and tilt included), the pupil (mm), the pixel pitch (arcmin), the
wavelengths (nm) and their channel weights, Stiles–Crawford, the PSFs' view, pixel integration
and aliasing rule, the precision, and the code that computes them — not on the accommodation,
the scene or the memory budget (a slice's kernel is that of its defocus ΔD, D).
:func:`bank_identity` lists all of it; its SHA-256 names the entry.

A :class:`BankStore` is a folder of entries (``<key>.npz``: the identity, the kernels per slice
ΔD, a SHA-256 checksum of them), written atomically (:func:`vrr.files.atomic_write`) and bounded
in size (least recently used entries removed first). An entry that cannot be read, whose
checksum or identity does not match, is removed and its kernels recomputed, never used.
:class:`StoredKernelBank` serves a render from an entry and computes what it lacks.

The folder: ``$VRR_CACHE_DIR`` when set (tests point it at a temporary folder), else the user's
cache folder (``platformdirs.user_cache_dir("vrr")``/banks; ``~/.cache/vrr/banks`` on Linux).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from vrr.files import atomic_write

#: Bumped when the entry layout changes: older entries are then stale.
CACHE_FORMAT = 1
#: The environment variables that choose the folder and its bound (bytes).
CACHE_DIR_ENV = "VRR_CACHE_DIR"
CACHE_BYTES_ENV = "VRR_CACHE_MAX_BYTES"
#: Default bound of the folder: about 50 renders of a 1 MP scene's 20 slices × 3 channels.
DEFAULT_CACHE_BYTES = 1 << 30
#: The modules whose code determines the kernels (their source is hashed into the identity).
KERNEL_CODE = ("optics/psf.py", "optics/chromatic.py", "optics/stiles_crawford.py",
               "wavefront/zernike.py")

_PACKAGE = Path(__file__).resolve().parent.parent
_code_digest: str | None = None


def code_digest() -> str:
    """SHA-256 of the source of the modules that compute kernels (:data:`KERNEL_CODE`)."""
    global _code_digest
    if _code_digest is None:
        h = hashlib.sha256()
        for name in KERNEL_CODE:
            h.update(name.encode())
            h.update((_PACKAGE / name).read_bytes())
        _code_digest = h.hexdigest()
    return _code_digest


def bank_identity(bank) -> dict:
    """Everything that determines the kernels of ``bank`` (a KernelBank), as plain JSON values.

    Floats are kept exactly (JSON writes Python's round-tripping repr).
    """
    import scipy

    b = bank.bank
    return {
        "format": CACHE_FORMAT,
        "code": code_digest(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "pupil_mm": float(b.pupil_mm),
        "pixel_arcmin": float(b.pixel_arcmin),
        "wavelengths_nm": [float(w) for w in b.wavelengths_nm],
        "weights": np.asarray(bank.weights, dtype=float).tolist(),
        "coefficients_um": [np.asarray(c, dtype=float).tolist() for c in b.coefficients],
        "sce_rho": [None if r is None else float(r) for r in b.sce_rho],
        "view": b.view,
        "integrate": bool(b.integrate),
        "aliasing": b.aliasing,
        "precision": b.precision,
    }


def identity_key(identity: dict) -> str:
    """The entry name of an identity: SHA-256 of its canonical JSON."""
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _checksum(defoci, kernels) -> str:
    h = hashlib.sha256(np.ascontiguousarray(defoci, dtype=np.float64).tobytes())
    for k in kernels:
        h.update(str(k.shape).encode())
        h.update(np.ascontiguousarray(k, dtype=np.float32).tobytes())
    return h.hexdigest()


def default_folder() -> Path:
    """``$VRR_CACHE_DIR``, else the user's cache folder for vrr plus ``banks``."""
    given = os.environ.get(CACHE_DIR_ENV)
    if given:
        return Path(given)
    import platformdirs

    return Path(platformdirs.user_cache_dir("vrr")) / "banks"


class BankStore:
    """A folder of kernel-bank entries, bounded to ``max_bytes`` (least recently used go first).

    Parameters
    ----------
    folder : path-like, optional
        Default :func:`default_folder`.
    max_bytes : int, optional
        Bound of the folder's entries, bytes (default ``$VRR_CACHE_MAX_BYTES`` or
        :data:`DEFAULT_CACHE_BYTES`).

    Attributes
    ----------
    notes : list of str
        What happened (entries rebuilt, removed), for ``--explain``.
    """

    def __init__(self, folder=None, *, max_bytes=None):
        self.folder = Path(folder) if folder is not None else default_folder()
        if max_bytes is None:
            max_bytes = int(os.environ.get(CACHE_BYTES_ENV, DEFAULT_CACHE_BYTES))
        self.max_bytes = int(max_bytes)
        self.notes: list[str] = []

    def path(self, key: str) -> Path:
        return self.folder / f"{key}.npz"

    def load(self, identity: dict) -> dict:
        """The kernels stored for ``identity``: {slice ΔD (D): float32 (channels, n, n)}.

        Empty when there is no entry; an entry that is unreadable, fails its checksum or belongs
        to another identity is removed (and noted) and nothing is returned from it.
        """
        path = self.path(identity_key(identity))
        if not path.is_file():
            return {}
        try:
            with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
                stored = json.loads(str(z["identity"]))
                defoci = np.asarray(z["defocus_d"], dtype=np.float64)
                kernels = [np.asarray(z[f"k{i}"]) for i in range(defoci.size)]
                checksum = str(z["checksum"])
            if stored != identity:
                raise ValueError("another identity")
            if checksum != _checksum(defoci, kernels):
                raise ValueError("checksum mismatch")
            if any(k.dtype != np.float32 or k.ndim != 3 for k in kernels):
                raise ValueError("kernels of the wrong type")
        except Exception as exc:  # any damage: rebuild, never use
            self.notes.append(f"kernel cache: entry {path.name} unusable ({exc}); rebuilt")
            path.unlink(missing_ok=True)
            return {}
        try:
            os.utime(path)  # recently used
        except OSError:
            pass
        return {float(d): k for d, k in zip(defoci, kernels, strict=True)}

    def save(self, identity: dict, kernels: dict) -> Path | None:
        """Write the entry of ``identity`` (atomically) and trim the folder to its bound.

        Returns the entry's path, or None when the folder cannot be written (a cache never
        fails a render: the reason is noted).
        """
        path = self.path(identity_key(identity))
        defoci = np.array(sorted(kernels), dtype=np.float64)
        arrays = [np.ascontiguousarray(kernels[d], dtype=np.float32) for d in defoci]
        payload = {f"k{i}": a for i, a in enumerate(arrays)}
        payload.update(identity=np.array(json.dumps(identity, sort_keys=True)),
                       defocus_d=defoci, checksum=np.array(_checksum(defoci, arrays)))
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            atomic_write(path, lambda tmp: np.savez(tmp, **payload), force=True)
        except Exception as exc:
            self.notes.append(f"kernel cache: not written ({exc})")
            return None
        self.trim(keep=path)
        return path

    def entries(self) -> list[Path]:
        try:
            return [p for p in self.folder.glob("*.npz") if not p.name.startswith(".")]
        except OSError:
            return []

    def trim(self, keep: Path | None = None) -> None:
        """Remove the least recently used entries until the folder holds at most ``max_bytes``
        (``keep``, just written, goes last)."""
        sized = []
        for p in self.entries():
            try:
                st = p.stat()
            except OSError:
                continue
            sized.append((p == keep, st.st_mtime, st.st_size, p))
        total = sum(s[2] for s in sized)
        for _, _, nbytes, p in sorted(sized, key=lambda s: (s[0], s[1])):
            if total <= self.max_bytes:
                break
            try:
                p.unlink()
                total -= nbytes
                self.notes.append(f"kernel cache: removed {p.name} (over "
                                  f"{self.max_bytes / 2**20:.0f} MiB)")
            except OSError:
                pass


class StoredKernelBank:
    """A :class:`~vrr.optics.psf.KernelBank` served from a :class:`BankStore` where it can be.

    Behaves as the bank it wraps (``bank(defocus_d, channel)``, :meth:`kernels`,
    :meth:`size_for`, :meth:`buffer_bytes`, ``precision``, ``sizes``, ``weights``,
    ``wavelengths_nm``, ``bank``): a slice whose kernels the entry holds is not computed. The
    entry is looked up on the first request, for the bank's state then (a quality preset may set
    the precision first). :meth:`save` writes the entry back when kernels were computed.

    Attributes
    ----------
    served : set
        Slice ΔD (D) served from the entry.
    computed : dict
        Kernels computed (slice ΔD → kernels), written by :meth:`save`.
    """

    def __init__(self, kernel_bank, store: BankStore):
        self.kernel_bank = kernel_bank
        self.store = store
        self.served: set = set()
        self.stored: dict = {}
        self.computed: dict = {}
        self.identity: dict | None = None

    # the wrapped bank's interface
    @property
    def bank(self):
        return self.kernel_bank.bank

    @property
    def weights(self):
        return self.kernel_bank.weights

    @property
    def wavelengths_nm(self):
        return self.kernel_bank.wavelengths_nm

    @property
    def sizes(self) -> dict:
        return self.kernel_bank.sizes

    @property
    def precision(self) -> str:
        return self.kernel_bank.precision

    @precision.setter
    def precision(self, precision):
        self.kernel_bank.precision = precision

    def size_for(self, defocus_d) -> int:
        return self.kernel_bank.size_for(defocus_d)

    def buffer_bytes(self, defocus_d, size) -> float:
        return self.kernel_bank.buffer_bytes(defocus_d, size)

    def _entry(self) -> dict:
        identity = bank_identity(self.kernel_bank)
        if identity != self.identity:  # first request, or the precision changed
            self.identity = identity
            self.stored = self.store.load(identity)
            self.computed = {}
        return self.stored

    def kernels(self, defocus_d) -> np.ndarray:
        """Every channel's kernel at ``defocus_d`` (D): float32, (channels, n, n), each sum 1."""
        key = round(float(defocus_d), 9)
        stored = self._entry()
        if key in stored:
            self.served.add(key)
            self.sizes[key] = stored[key].shape[-1]
            return stored[key]
        if key not in self.computed:
            self.computed[key] = self.kernel_bank.kernels(key)
        return self.computed[key]

    def __call__(self, defocus_d, channel):
        return self.kernels(defocus_d)[0 if channel is None else channel]

    def save(self) -> Path | None:
        """Write the entry (stored and computed kernels) when any were computed."""
        if not self.computed or self.identity is None:
            return None
        return self.store.save(self.identity, {**self.stored, **self.computed})

    def describe(self) -> str:
        """One line for ``--explain``."""
        hits, misses = len(self.served), len(self.computed)
        return (f"kernel cache: {hits} of {hits + misses} slices' kernels from "
                f"{self.store.folder}" + (f", {misses} computed" if misses else ""))


__all__ = ["BankStore", "StoredKernelBank", "bank_identity", "identity_key", "default_folder",
           "code_digest", "CACHE_FORMAT", "CACHE_DIR_ENV", "CACHE_BYTES_ENV",
           "DEFAULT_CACHE_BYTES"]
