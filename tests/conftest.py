"""Helpers the test modules share."""

import os
import threading

import pytest


def without_blocking(call, path):
    """Run ``call(path)`` in a thread; fail (after unblocking it) if it waits on the FIFO.

    Returns ``{"result": ...}`` or ``{"error": exception}``.
    """
    box = {}

    def target():
        try:
            box["result"] = call(path)
        except Exception as exc:  # handed back to the test
            box["error"] = exc

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(10)
    if thread.is_alive():  # blocked opening the FIFO: give it a writer that closes at once
        os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))
        thread.join(10)
        pytest.fail(f"reading {path} blocked (a FIFO must be refused, not read)")
    return box


def write_uint16_png(path, counts):
    """A one-channel 16-bit PNG of ``counts`` (H×W), the integer depth maps scanners write."""
    import numpy as np
    import OpenImageIO as oiio

    counts = np.asarray(counts, dtype=np.uint16)
    spec = oiio.ImageSpec(counts.shape[1], counts.shape[0], 1, "uint16")
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    assert out.write_image(counts[:, :, np.newaxis])
    out.close()


@pytest.fixture(autouse=True)
def kernel_cache_in_tmp(tmp_path_factory, monkeypatch):
    """Every test's kernel cache (vrr.optics.bank_cache) lives in a fresh temporary folder, never
    in the user's cache folder."""
    monkeypatch.setenv("VRR_CACHE_DIR", str(tmp_path_factory.mktemp("vrr-cache")))
