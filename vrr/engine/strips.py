"""The strip scheduler: slices' strips of rows blurred on all cores, handed back in depth order.

The compositing maths (:mod:`vrr.engine.composite`) asks for each layer's strips in turn; this
module keeps the cores busy meanwhile. Work goes out in units: a layer's planes (the fill of its
hidden parts), then its strips, each blurred on one core by FFT (overlap-add: the strips' blurs
sum to the layer's). Strips run ``threads`` at a time, those of the next layers too, and come
back in order; what is in flight is bounded (two layers' planes, ``threads + 1`` strips, about
``flight_bytes`` of them but one strip per thread at least: with fewer, a core waits on the
compositing). Strips depend on their layer alone, so the result does not depend on the number of
threads.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from vrr.errors import VrrInputError


def thread_count(workers, tasks: int) -> int:
    """Threads that blur strips side by side, each with one scipy.fft worker.

    ``workers`` is scipy.fft's: None, one core (scipy's default); −1, all cores; n, n cores.
    With several cores the strips are shared out, one core each: on the small grids most strips
    have, one transform gains little from a second thread while two strips gain twice. At most
    ``tasks`` threads.
    """
    if workers is None:
        return 1
    if isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers == 0:
        raise VrrInputError(f"`workers` must be None, −1 (all cores) or a number of cores ≥ 1; "
                            f"got {workers!r}")
    cores = os.cpu_count() or 1
    n = cores if workers < 0 else int(workers)
    return max(1, min(n, cores, tasks))


class _Inline:
    """An executor that runs each task at once, in the calling thread (one core)."""

    def submit(self, fn, *args):
        future = Future()
        future.set_result(fn(*args))
        return future

    def shutdown(self, wait=True):
        pass


class StripScheduler:
    """Blurs the strips of ``layers`` (near to far) ahead of the compositing, on ``threads`` cores.

    Parameters
    ----------
    layers : sequence
        The layers in the order they are composited; each has ``strips`` (a list of (first,
        last) output rows) and ``strip_bytes`` (the memory one strip in flight holds).
    planes_of : callable ``(layer) -> planes``
        Makes a layer's planes (its hidden parts filled); run once per layer, before its strips.
    strip_of : callable ``(layer, planes_future, index) -> parts``
        Blurs strip ``index`` of a layer (waiting on its planes).
    threads : int
        Cores (1: everything runs in the calling thread, when asked for).
    flight_bytes : int
        About how many bytes of strips may be in flight.

    Use as a context manager; :meth:`strips` yields a layer's strips in order.
    """

    def __init__(self, layers: Sequence, planes_of: Callable, strip_of: Callable, *,
                 threads: int, flight_bytes: int):
        self.layers, self.planes_of, self.strip_of = layers, planes_of, strip_of
        self.threads, self.flight_bytes = threads, flight_bytes
        self._pool = None
        self._planes: dict = {}   # layer index → its planes (a future)
        self._queue: deque = deque()  # strips submitted: (layer index, strip, future)
        self._next = (0, 0)       # the next strip to submit: (layer index, strip index)
        self._ahead = threads + 1 if threads > 1 else 1  # submitted, not yet handed back

    def __enter__(self):
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else _Inline()
        return self

    def __exit__(self, *exc):
        self._pool.shutdown(wait=True)
        self._queue.clear()
        self._planes.clear()
        return False

    def _submit(self) -> None:
        layers, pool = self.layers, self._pool
        i, j = self._next
        while i < len(layers) and len(self._queue) < self._ahead:
            layer = layers[i]
            held = sum(layers[q[0]].strip_bytes for q in self._queue)
            if self._queue and held + layer.strip_bytes > max(self.flight_bytes,
                                                              self.threads * layer.strip_bytes):
                break
            if i not in self._planes:
                self._planes[i] = pool.submit(self.planes_of, layer)
            if self.threads > 1 and i + 1 < len(layers) and i + 1 not in self._planes:
                # the next layer's fill runs while this one's strips are blurred
                self._planes[i + 1] = pool.submit(self.planes_of, layers[i + 1])
            self._queue.append((i, layer.strips[j],
                                pool.submit(self.strip_of, layer, self._planes[i], j)))
            j += 1
            if j == len(layer.strips):
                i, j = i + 1, 0
        self._next = (i, j)

    def strips(self, i: int) -> Iterator[tuple[tuple[int, int], list]]:
        """Layer ``i``'s strips in order: ``((first, last) output rows, parts)`` each."""
        for _ in self.layers[i].strips:
            self._submit()
            index, strip, future = self._queue.popleft()
            assert index == i, "strips are handed back in the order they were planned"
            parts = [future.result()]
            del future  # it holds the strip's results until dropped
            yield strip, parts.pop()  # and nothing here holds them once handed back
        self._planes.pop(i, None)


__all__ = ["StripScheduler", "thread_count"]
