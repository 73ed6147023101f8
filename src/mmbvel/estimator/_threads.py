"""One BLAS thread while a frame is estimated.

The estimator's matrix products are small (a few rows against the few
thousand spectrum samples of a fit) and many. A multi-threaded BLAS
(numpy's OpenBLAS starts one thread per core) hands each of them to its
thread pool, which costs more than the product; on a machine whose cores
are busy (a vehicle computer running its other nodes, a cluster worker)
a product then waits for a time slice, several milliseconds. Measured on
a 2-core machine under load: a 256 x 192 frame on a stream took 2.9 ms
with OpenBLAS's two threads and 1.5 ms with one; a frame seen alone 24
and 6.4 ms.

:func:`one_blas_thread` limits the BLAS libraries loaded in the process to
one thread for the duration of a ``with`` block and restores their own count after
it (nested and concurrent calls share one limit: the last to leave
restores it). It uses :mod:`threadpoolctl`'s controllers of the loaded
libraries (OpenBLAS, MKL, BLIS); about 7 us a call.
"""

from __future__ import annotations

import threading

__all__ = ["one_blas_thread"]

_lock = threading.Lock()
_state = {"depth": 0, "libs": None, "saved": ()}


def _blas_libraries():
    """The BLAS libraries' threadpoolctl controllers (found once, on first use: numpy's and scipy's are loaded then)."""
    if _state["libs"] is None:
        try:
            from threadpoolctl import ThreadpoolController

            _state["libs"] = list(ThreadpoolController().select(user_api="blas").lib_controllers)
        except Exception:  # noqa: BLE001 - no controllable BLAS: nothing to limit
            _state["libs"] = []
    return _state["libs"]


def _enter() -> None:
    with _lock:
        if _state["depth"] == 0:
            libs = _blas_libraries()
            saved = []
            for lib in libs:
                n = lib.num_threads
                saved.append(n)
                if n != 1:
                    lib.set_num_threads(1)
            _state["saved"] = tuple(saved)
        _state["depth"] += 1


def _leave() -> None:
    with _lock:
        _state["depth"] -= 1
        if _state["depth"] == 0:
            for lib, n in zip(_state["libs"], _state["saved"]):
                if n != 1:
                    lib.set_num_threads(n)


class _OneBlasThread:
    """The context of :func:`one_blas_thread`."""

    __slots__ = ()

    def __enter__(self):
        _enter()
        return self

    def __exit__(self, *exc):
        _leave()
        return False


_ONE = _OneBlasThread()


def one_blas_thread():
    """A context in which the BLAS libraries run on one thread (see the module's notes); reusable and nestable."""
    return _ONE
