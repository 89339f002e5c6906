"""A scene as a population of eyes sees it: one Dask task per eye, nothing lost on the way.

The same code path runs on a ``LocalCluster`` (worker processes on this machine) and on any
Dask cluster named by its scheduler's address (docs/cohort.md: starting a scheduler and
workers). The scene is scattered to the workers once; each task renders one eye with
:func:`vrr.simulate` (or another method) and hands the image back, and the client writes it
atomically and records it in the manifest ``cohort.json``, which is itself replaced atomically.
A rerun skips the eyes whose images exist (atomic writes: an image that exists is complete), so
a killed run resumes where it stopped.
"""

from __future__ import annotations

import json
import math
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vrr.errors import VrrInputError
from vrr.files import atomic_write

MANIFEST = "cohort.json"
FORMAT = "vrr-cohort"
VERSION = 1
#: Eye files a folder of eyes may hold.
EYE_SUFFIXES = (".csv", ".json", ".txt", ".tsv")
#: The manifest is rewritten at most this often while eyes finish (and always at the end), s:
#: rewriting a 10 000-eye list after every eye would cost more than the eyes.
MANIFEST_INTERVAL_S = 1.0


@dataclass
class EyeTask:
    """One eye of a cohort: its name (the output's stem), where it came from, and the eye (or
    the one-line reason it could not be read)."""

    name: str
    source: str
    eye: object = None
    error: str = ""


@dataclass
class CohortResult:
    """What a cohort run did: the manifest's records and the summaries written."""

    records: list
    rendered: int
    skipped: int
    failed: int
    summaries: dict = field(default_factory=dict)
    manifest: Path | None = None


#: The most virtual eyes one cohort draws (``virtual:N``): a million files and renders is no
#: study one machine finishes, and the draw alone would need tens of GB.
MAX_VIRTUAL_EYES = 100_000

def eye_tasks(spec, *, out, eye_pupil_mm=None, eye_wavelength_nm=None, eye_side=None,
              force=False) -> list[EyeTask]:
    """The eyes ``spec`` names: ``FILE`` (one eye), ``DIR`` (its eye files, sorted by name) or
    ``virtual:N[:SEED]`` (Indiana virtual eyes, seed 0 by default, written to ``out/eyes``).

    An eye file that cannot be read becomes a task with its one-line error (the cohort goes on);
    a spec that names nothing is a :class:`VrrInputError`.
    """
    from vrr.optics.eye import Eye

    spec = str(spec)
    if spec.startswith("virtual:"):
        from vrr.wavefront.population import write_virtual_eyes

        parts = spec.split(":")
        try:
            n = int(parts[1])
            seed = int(parts[2]) if len(parts) > 2 else 0
            if len(parts) > 3 or n < 1 or seed < 0:
                raise ValueError
        except (ValueError, IndexError):
            raise VrrInputError(f"--eyes {spec}: write virtual:N or virtual:N:SEED (N ≥ 1 eyes, "
                                "SEED ≥ 0)") from None
        if n > MAX_VIRTUAL_EYES:
            raise VrrInputError(f"--eyes {spec}: at most {MAX_VIRTUAL_EYES} virtual eyes a "
                                "cohort (each is a file and a render); split the study into "
                                "cohorts with different seeds")
        files = write_virtual_eyes(Path(out) / "eyes", n, seed=seed, force=force)
    else:
        path = Path(spec)
        if path.is_dir():
            files = sorted(p for p in path.iterdir()
                           if p.is_file() and p.suffix.lower() in EYE_SUFFIXES
                           and not p.name.startswith("."))
            if not files:
                raise VrrInputError(f"--eyes {spec}: the folder holds no eye files "
                                    f"({', '.join(EYE_SUFFIXES)})")
        elif path.is_file():
            files = [path]
        else:
            raise VrrInputError(f"--eyes {spec}: no such file or folder; give an eye file, a "
                                "folder of eye files or virtual:N[:SEED]")
    tasks, names = [], set()
    for f in files:
        name = f.stem if f.stem not in names else f"{f.stem}_{f.suffix.lstrip('.')}"
        names.add(name)
        try:
            eye = Eye.from_file(f, pupil_mm=eye_pupil_mm, wavelength_nm=eye_wavelength_nm)
            if eye_side:
                eye = eye.as_side(eye_side)
            tasks.append(EyeTask(name, str(f), eye))
        except VrrInputError as exc:
            tasks.append(EyeTask(name, str(f), error=_one_line(exc)))
    return tasks


def _one_line(message) -> str:
    return " ".join(str(message).split())


def render_eye(scene, eye, settings: dict):
    """One eye's image, on a worker: ``(image or None, seconds, error, warnings)``.

    ``settings``: ``eye_options`` (EyeOptics keywords but the eye), ``render_options``
    (simulate's keywords), ``method`` and ``threads`` (the render's threads; −1 all cores).
    A user's mistake (:class:`VrrInputError`: an impossible pupil for this eye) and an internal
    failure both come back as a one-line error, so that the cohort goes on.
    """
    from vrr.methods import render
    from vrr.methods.slices import simulate
    from vrr.optics.eye_optics import EyeOptics

    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            threads = settings.get("threads", -1)
            optics = EyeOptics(eye, workers=threads, **settings["eye_options"])
            if settings.get("method", "slices") == "slices":
                image = simulate(scene, optics, workers=threads,
                                 wavelengths_per_channel=optics.wavelengths_per_channel,
                                 **settings.get("render_options", {}))
            else:
                image = render(scene, optics, method=settings["method"],
                               **settings.get("render_options", {}))
            error = ""
        except VrrInputError as exc:
            image, error = None, _one_line(exc)
        except MemoryError as exc:
            image, error = None, f"out of memory: {_one_line(exc)}"
        except Exception as exc:  # noqa: BLE001 (one eye's failure must not stop the others)
            image, error = None, f"internal error: {type(exc).__name__}: {_one_line(exc)}"
    notes = sorted({_one_line(w.message) for w in caught})
    return image, time.perf_counter() - start, error, notes


def memory_per_render_bytes(scene) -> int:
    """Estimated peak of one render, bytes: the scene (colour and depth) held by the worker plus
    the measured 6.3–7.8× the float32 RGB frame of an untiled render (README, "Memory"),
    rounded up to 10×."""
    return int(scene.rgb.nbytes + scene.depth_m.nbytes + 10 * scene.rgb.nbytes)


def plan_workers(scene, *, workers=None, cores=None, memory_bytes=None) -> tuple[int, int]:
    """(worker processes, render threads each) for a LocalCluster on this machine: by default
    one process per two cores (each render's strips use both: benchmarks/cohort.py measured that
    ahead of a process per core on 2 cores), fewer when half the memory would not hold their
    renders."""
    cores = cores or os.cpu_count() or 1
    if workers is None:
        per = memory_per_render_bytes(scene)
        room = (memory_bytes or 8 * 2**30) // 2
        workers = max(1, min(cores // 2, room // max(1, per)))
    return int(workers), max(1, cores // int(workers))


class Manifest:
    """``cohort.json``: the run's settings and one record per eye, replaced atomically."""

    def __init__(self, folder: Path, settings: dict, *, force: bool):
        self.path = folder / MANIFEST
        settings = json.loads(json.dumps(settings))  # as it reads back (tuples become lists)
        self.settings = settings
        self.records: dict[str, dict] = {}
        self.summaries: dict = {}
        self._written = 0.0
        if self.path.exists() and not force:
            try:
                old = json.loads(self.path.read_text(encoding="utf-8"))
                if old.get("format") != FORMAT:
                    raise ValueError("not a vrr cohort manifest")
                old_settings = old.get("settings", {})
                self.records = {r["eye"]: r for r in old.get("eyes", [])}
            except (ValueError, KeyError, TypeError, AttributeError) as exc:
                raise VrrInputError(f"{self.path}: unreadable ({_one_line(exc)}); use another "
                                    "--out, or --force to start the cohort afresh") from None
            if old_settings != settings:
                changed = sorted(k for k in set(old_settings) | set(settings)
                                 if old_settings.get(k) != settings.get(k))
                raise VrrInputError(f"{self.path}: this folder holds a cohort run with other "
                                    f"settings ({', '.join(changed)}); use another --out, or "
                                    "--force to redo every eye")

    def record(self, rec: dict) -> None:
        self.records[rec["eye"]] = rec

    def write(self, *, now=False) -> None:
        if not now and time.monotonic() - self._written < MANIFEST_INTERVAL_S:
            return
        records = list(self.records.values())
        doc = {"format": FORMAT, "version": VERSION, "settings": self.settings,
               "ok": sum(r["status"] == "ok" for r in records),
               "failed": sum(r["status"] == "failed" for r in records),
               "eyes": records, "summaries": self.summaries}
        text = json.dumps(doc, indent=1, ensure_ascii=False) + "\n"
        atomic_write(self.path, lambda tmp: tmp.write_text(text, encoding="utf-8"), force=True)
        self._written = time.monotonic()


def _client(scheduler, workers, threads):
    """A distributed Client: on the cluster at ``scheduler``, or on a new LocalCluster."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="20s"), None
        except (OSError, TimeoutError) as exc:
            raise VrrInputError(f"--scheduler {scheduler}: cannot reach the scheduler "
                                f"({_one_line(exc)}); start one with `dask scheduler` "
                                "(docs/cohort.md)") from None
    # The worker processes start with Ctrl-C ignored (Python keeps an ignored SIGINT ignored):
    # an interrupt reaches this process alone, which closes the cluster, instead of every
    # worker printing its own KeyboardInterrupt traceback.
    import signal
    import threading

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    return Client(cluster), cluster


def run_cohort(scene, tasks, *, out, settings, scheduler=None, workers=None, force=False,
               summaries=True, memory_bytes=None, progress=None, explain=None) -> CohortResult:
    """Render ``scene`` through every eye of ``tasks`` on Dask and write the cohort's outputs.

    Parameters
    ----------
    scene : vrr.Scene
        Loaded once here and scattered to the workers.
    tasks : list of EyeTask
        The eyes (:func:`eye_tasks`); those with an error are recorded as failed.
    out : path-like
        Folder: ``images/NAME.exr`` (linear float32, one per eye), ``cohort.json``, and the
        summaries ``mean.exr``, ``p10.exr``, ``p90.exr`` (with PNGs) and ``contact_sheet.png``.
    settings : dict
        ``eye_options``, ``render_options``, ``method`` (see :func:`render_eye`); recorded in the
        manifest (a rerun with other settings is refused without ``force``).
    scheduler : str, optional
        A running scheduler's address (``tcp://HOST:PORT``); default a LocalCluster of
        ``workers`` processes (:func:`plan_workers`).
    force : bool
        Redo every eye (and replace the summaries).
    progress : callable, optional
        ``progress(done, total, record)`` after each eye.
    explain : callable, optional
        Receives the plan, a line at a time.

    Returns
    -------
    CohortResult
    """
    from distributed import as_completed

    from vrr.scenes.io import write_image

    out = Path(out)
    (out / "images").mkdir(parents=True, exist_ok=True)
    manifest = Manifest(out, settings, force=force)
    todo, records, skipped = [], [], 0
    for t in tasks:
        image = out / "images" / f"{t.name}.exr"
        if t.error:
            records.append({"eye": t.name, "source": t.source, "output": None,
                            "status": "failed", "seconds": 0.0, "error": t.error})
        elif image.exists() and not force:
            old = manifest.records.get(t.name, {})
            records.append({"eye": t.name, "source": t.source, "output": str(image.relative_to(
                out)), "status": "ok", "seconds": old.get("seconds"), "error": ""})
            skipped += 1
        else:
            todo.append((t, image))
    for rec in records:
        manifest.record(rec)
    if scheduler:
        n_workers, threads = None, -1  # each worker's render uses the cores it has
    else:
        n_workers, threads = plan_workers(scene, workers=workers, memory_bytes=memory_bytes)
    if explain:
        per = memory_per_render_bytes(scene)
        h, w = scene.rgb.shape[:2]
        explain(f"cohort: {len(tasks)} eyes: {len(todo)} to render, {skipped} already done, "
                f"{sum(bool(t.error) for t in tasks)} unreadable")
        explain(f"scene {scene.name or '(arrays)'}: {w}×{h}, {scene.rgb.nbytes / 2**20:.1f} MiB "
                "of colour, scattered once to every worker")
        where = (f"the cluster at {scheduler}" if scheduler else
                 f"a LocalCluster of {n_workers} worker process(es), {threads} render "
                 "thread(s) each")
        explain(f"workers: {where}; one eye at a time per worker")
        amount = f"{per / 2**30:.2f} GiB" if per >= 2**30 else f"{per / 2**20:.1f} MiB"
        explain(f"memory per worker: about {amount} (the scene, and a render's peak of ~10× "
                "the RGB frame) plus the PSF kernels of the eye's blur")
        explain(f"outputs: {out}/images/NAME.exr, {out}/{MANIFEST}; summaries mean, p10, p90, "
                "contact sheet")
    settings = dict(settings, threads=threads)
    rendered = 0
    total = len(tasks)
    done = 0
    for rec in records:  # the eyes already done, and those that could not be read
        done += 1
        if progress and rec["status"] == "failed":
            progress(done, total, rec)
    if progress:
        progress(done, total, None)
    if todo:
        client, cluster = _client(scheduler, n_workers, threads)
        try:
            scattered = client.scatter(scene, broadcast=True)
            futures = {}
            for t, image in todo:
                f = client.submit(render_eye, scattered, t.eye, settings, pure=False,
                                  key=f"vrr-eye-{t.name}-{os.getpid()}-{time.time_ns()}")
                futures[f] = (t, image)
            for f in as_completed(futures):
                t, image = futures[f]
                try:
                    pixels, seconds, error, notes = f.result()
                except Exception as exc:  # noqa: BLE001 (a worker died: this eye failed)
                    pixels, seconds, error, notes = None, 0.0, (
                        f"worker lost: {type(exc).__name__}: {_one_line(exc)}"), []
                rec = {"eye": t.name, "source": t.source, "output": None,
                       "status": "failed", "seconds": round(float(seconds), 3), "error": error}
                if notes:
                    rec["warnings"] = notes
                if pixels is not None:
                    write_image(image, pixels, force=True)
                    rec.update(output=str(image.relative_to(out)), status="ok")
                    rendered += 1
                f.release()
                manifest.record(rec)
                manifest.write()
                done += 1
                if progress:
                    progress(done, total, rec)
        except KeyboardInterrupt:  # closing the cluster now loses workers: not an error
            import logging

            logging.getLogger("distributed").setLevel(logging.CRITICAL)
            raise
        finally:  # interrupted or not, the manifest holds every eye written so far
            manifest.write(now=True)
            client.close()
            if cluster is not None:
                cluster.close()
    order = {t.name: i for i, t in enumerate(tasks)}
    manifest.records = dict(sorted(manifest.records.items(),
                                   key=lambda kv: order.get(kv[0], math.inf)))
    ok = [out / r["output"] for r in manifest.records.values()
          if r["status"] == "ok" and r["eye"] in order]
    written = {}
    if summaries and ok:
        written = write_summaries(out, ok, encoding=scene.encoding,
                                  fresh=rendered > 0 or force, memory_bytes=memory_bytes)
        manifest.summaries = {k: str(Path(v).relative_to(out)) for k, v in written.items()}
    manifest.write(now=True)
    failed = sum(r["status"] == "failed" for r in manifest.records.values()
                 if r["eye"] in order)
    return CohortResult(list(manifest.records.values()), rendered, skipped, failed, written,
                        manifest.path)


def write_summaries(out, images, *, encoding="srgb", fresh=True, memory_bytes=None) -> dict:
    """The population summaries of ``images`` in ``out``: ``mean``, ``p10``, ``p90`` (EXR,
    linear, and PNG in ``encoding``) and ``contact_sheet.png``. With ``fresh`` False, summaries
    that exist are kept (a rerun that rendered nothing rewrites nothing)."""
    from vrr.population.summaries import contact_sheet, population_images
    from vrr.scenes.io import write_image

    out = Path(out)
    names = {"mean": "mean", "p10": "p10", "p90": "p90"}
    files = {f"{k}_{ext}": out / f"{v}.{ext}" for k, v in names.items() for ext in ("exr", "png")}
    files["contact_sheet"] = out / "contact_sheet.png"
    if not fresh and all(p.exists() for p in files.values()):
        return {k: str(p) for k, p in files.items()}
    budget = (memory_bytes or 8 * 2**30) // 4
    images_ = population_images(images, max_memory_bytes=budget, scratch=out)
    png = "srgb" if encoding == "linear" else encoding
    for k in names:
        write_image(files[f"{k}_exr"], images_[k], force=True)
        write_image(files[f"{k}_png"], np.clip(images_[k], 0, None), encoding=png, force=True)
    write_image(files["contact_sheet"], contact_sheet(images), encoding=png, force=True)
    return {k: str(p) for k, p in files.items()}


__all__ = ["EyeTask", "CohortResult", "Manifest", "MANIFEST", "eye_tasks", "render_eye",
           "run_cohort", "plan_workers", "memory_per_render_bytes", "write_summaries"]
