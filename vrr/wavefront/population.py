"""Virtual eyes: coefficients drawn from the Indiana Aberration Study's population statistics.

Thibos et al. model a normal population's OSA coefficients (µm, j = 0..35, 6.0 mm pupil) as a
multivariate normal with the sample mean and covariance of 200 measured eyes (Thibos, Hong,
Bradley & Cheng 2002; the virtual-eye model of Thibos et al. 2009). The statistics describe eyes
in left-eye (OS) orientation (the right eyes were mirrored before pooling: vrr/wavefront/data/
README.md); a right eye (OD) is a draw mirrored by :func:`vrr.wavefront.zernike.mirror_x`
(docs/conventions.md §3). Draws are reproducible by seed on any platform: standard normals from
NumPy's PCG64 generator times a fixed Cholesky factor.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from vrr.checks import choice, count
from vrr.checks import seed as check_seed
from vrr.errors import VrrInputError
from vrr.wavefront.coefficients import CoefficientRecord, read_coefficients, write_eye
from vrr.wavefront.zernike import mirror_x

#: The pupil diameter (mm) and the wavelength (nm, assumed as ISETBio does) of the statistics.
POPULATION_PUPIL_MM = 6.0
POPULATION_WAVELENGTH_NM = 550.0
#: Measured eyes behind the statistics (100 OD mirrored + 100 OS).
POPULATION_EYES = 200
SIDE_CHOICES = ("alternate", "OD", "OS")

_CITATION = ("Thibos, Hong, Bradley & Cheng 2002, JOSA A 19:2329-2348 (Indiana Aberration "
             "Study); virtual eyes: Thibos et al. 2009, Ophthalmic Physiol Opt")


def _table(name):
    text = resources.files("vrr.wavefront").joinpath("data", name).read_text(encoding="utf-8")
    rows = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    return rows


@dataclass(frozen=True)
class PopulationModel:
    """A multivariate normal over OSA coefficients, in left-eye (OS) orientation.

    Attributes
    ----------
    mean_um : ndarray, shape (K,)
        Mean coefficients, µm, j from 0.
    covariance_um2 : ndarray, shape (K, K)
        Their covariance, µm² (symmetric positive definite).
    pupil_mm : float
        The pupil the coefficients refer to, mm.
    wavelength_nm : float
        The wavelength they refer to, nm.
    """

    mean_um: np.ndarray
    covariance_um2: np.ndarray
    pupil_mm: float = POPULATION_PUPIL_MM
    wavelength_nm: float = POPULATION_WAVELENGTH_NM

    @classmethod
    def indiana(cls) -> PopulationModel:
        """The Indiana Aberration Study at 6.0 mm (the files in vrr/wavefront/data)."""
        rows = _table("IASstats60_mean_sd.csv")
        header = rows[0].split(",")
        col = header.index("sample_mean_um")
        mean = np.array([float(r.split(",")[col]) for r in rows[1:]])
        cov = np.array([[float(v) for v in r.split(",")] for r in _table("IASstats60_cov_S.csv")])
        return cls(mean, cov)

    def __post_init__(self):
        mean = np.asarray(self.mean_um, dtype=np.float64)
        cov = np.asarray(self.covariance_um2, dtype=np.float64)
        if mean.ndim != 1 or cov.shape != (mean.size, mean.size):
            raise VrrInputError(f"`covariance_um2` must be {mean.size}×{mean.size} for "
                                f"{mean.size} mean coefficients; got shape {cov.shape}")
        if not np.allclose(cov, cov.T, rtol=0, atol=1e-12 * max(1.0, np.abs(cov).max())):
            raise VrrInputError("`covariance_um2` must be symmetric")
        object.__setattr__(self, "mean_um", mean)
        object.__setattr__(self, "covariance_um2", (cov + cov.T) / 2)

    @property
    def cholesky(self) -> np.ndarray:
        """Lower-triangular L with L Lᵀ = covariance, µm."""
        try:
            return np.linalg.cholesky(self.covariance_um2)
        except np.linalg.LinAlgError:
            raise VrrInputError("`covariance_um2` must be positive definite") from None

    def draw_os(self, n, *, seed) -> np.ndarray:
        """``n`` coefficient vectors (µm, shape (n, K)) in left-eye orientation, by ``seed``."""
        n = count(n, "n")
        rng = np.random.Generator(np.random.PCG64(check_seed(seed)))
        z = rng.standard_normal((n, self.mean_um.size))
        # Row by row without BLAS: the result does not depend on n (eye i is the same in a
        # cohort of 10 or of 10 000) nor on the BLAS library's blocking.
        return self.mean_um + np.einsum("nk,jk->nj", z, self.cholesky, optimize=False)

    def eyes(self, n, *, seed, sides="alternate") -> list[CoefficientRecord]:
        """``n`` virtual eyes as coefficient records, reproducible by ``seed``.

        Parameters
        ----------
        n : int
            Number of eyes (≥ 1).
        seed : int
            Random seed (≥ 0): the same seed gives the same eyes, and the first k of n eyes
            are the k eyes drawn with n = k.
        sides : {'alternate', 'OD', 'OS'}
            'alternate': eye i is OD for even i, OS for odd i (independent draws; the model
            has no fellow-eye correlation); or every eye the one side. An OD eye is its draw
            mirrored (x → −x).
        """
        choice(sides, "sides", SIDE_CHOICES)
        draws = self.draw_os(n, seed=seed)
        records = []
        for i, c in enumerate(draws):
            side = sides if sides != "alternate" else ("OD" if i % 2 == 0 else "OS")
            coeffs = mirror_x(c) if side == "OD" else c
            meta = {"provenance": f"virtual eye {i} of seed {seed}: a draw from the Indiana "
                                  f"Aberration Study's multivariate normal at 6.0 mm "
                                  f"({_CITATION}); research use only",
                    "orientation": f"{side} (OS draws; OD mirrored)" if side == "OD"
                    else "OS (as drawn)",
                    "wavelength_note": "550 nm assumed, as ISETBio treats the study's data"}
            records.append(CoefficientRecord(coefficients_um=coeffs, pupil_mm=self.pupil_mm,
                                             wavelength_nm=self.wavelength_nm, side=side,
                                             meta=meta))
        return records


def virtual_eye_name(index: int, side: str) -> str:
    """File stem of virtual eye ``index``: ``virtual_0007_OS``."""
    return f"virtual_{index:04d}_{side}"


def write_virtual_eyes(folder, n, *, seed, sides="alternate", force=False) -> list[Path]:
    """Draw ``n`` Indiana virtual eyes and write them as vrr eye files in ``folder``.

    Files are named :func:`virtual_eye_name` ``.csv`` (vrr self-describing CSV, µm, 6.0 mm,
    550 nm, the side recorded). An existing file with the same content is left as it is (a
    rerun with the same seed rewrites nothing); one that differs is replaced only with
    ``force``. Returns the paths, in eye order.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, record in enumerate(PopulationModel.indiana().eyes(n, seed=seed, sides=sides)):
        path = folder / f"{virtual_eye_name(i, record.side)}.csv"
        if path.exists() and not force:
            old = read_coefficients(path)
            if not np.array_equal(old.coefficients_um, record.coefficients_um):
                raise VrrInputError(f"{path}: holds a different eye (another seed?); use another "
                                    "folder, or --force to replace it")
        else:
            write_eye(path, record, force=force)
        paths.append(path)
    return paths


__all__ = ["PopulationModel", "POPULATION_PUPIL_MM", "POPULATION_WAVELENGTH_NM",
           "POPULATION_EYES", "SIDE_CHOICES", "virtual_eye_name", "write_virtual_eyes"]
