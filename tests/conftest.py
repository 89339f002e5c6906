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
