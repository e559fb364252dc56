r"""One BLAS thread for the package's own per-step work, the user's thread settings untouched outside it.

numpy and scipy each bundle an OpenBLAS, and each starts a pool of threads (one per core) for its matrix
products and factorisations.  On the matrices of a control step (sizes 8–60) the threads cost more than they
share: between calls they spin waiting for work, the two pools against each other and against whatever else
runs on the machine.  On a busy 2-core machine a 10 s NMPC run took 6.1 ms a step with the default two
threads and 2.3 ms with one (`bench/bench_control.py` measures the steps with and without this guard).

`one_blas_thread` is a re-entrant context manager.  The outermost entry sets every BLAS library that
threadpoolctl finds to one thread (those not at one already) and the matching exit sets each back to the
number it had, so a user's own setting (``threadpoolctl.threadpool_limits``, ``OPENBLAS_NUM_THREADS``) holds
everywhere outside the package's calls.  `pdip_mj.controllers.Controller` runs each step (estimate, QP,
solve, fallback) and its construction inside it.  OpenBLAS's setting is process-wide: while a step runs,
BLAS calls that other Python threads of the process make meanwhile run with one thread too.

The libraries are threadpoolctl's, found once, at the first entry (a BLAS loaded later, by another package,
is not limited; the package's steps do not call it).  For OpenBLAS the setting is read and written through
its own C functions (``openblas_get_num_threads``/``openblas_set_num_threads``, found in the controller's
``dynlib``): ~1.8 µs an entry and exit for both libraries, where the controllers' Python methods took ~9 µs
(with threadpoolctl's hand-over of its "controlling thread"), ``ThreadpoolController.limit`` ~11 µs and
``threadpoolctl.threadpool_limits(1)`` ~280 µs (it finds the libraries again each time).  threadpoolctl's
controlling-thread bookkeeping (which Python thread may change OpenBLAS's process-wide pool) is left as it was.
"""

from __future__ import annotations

import itertools
import threading
from collections.abc import Callable
from typing import Any

from threadpoolctl import ThreadpoolController

__all__ = ["OneBlasThread", "blas_libraries", "one_blas_thread"]


def blas_libraries() -> list[Any]:
    """threadpoolctl's controllers of the BLAS libraries loaded now (numpy's and scipy's OpenBLAS)."""
    return [library for library in ThreadpoolController().lib_controllers if library.user_api == "blas"]


class _Library:
    """The number-of-threads getter and setter of one library: for OpenBLAS on its own threads (the wheels'),
    OpenBLAS's C functions themselves, found in threadpoolctl's ``dynlib`` (0.1 µs a call, where the
    controller's methods take 0.4–0.8 µs in Python); else the controller's ``num_threads`` and
    ``set_num_threads``."""

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.get: Callable[[], int | None] = lambda: controller.num_threads
        self.set: Callable[[int], Any] = controller.set_num_threads
        if controller.internal_api == "openblas" and getattr(controller, "threading_layer", None) != "openmp":
            dynlib = getattr(controller, "dynlib", None)
            for prefix, suffix in itertools.product(("", "scipy_"), ("", "64_", "_64")):
                get = getattr(dynlib, f"{prefix}openblas_get_num_threads{suffix}", None)
                set_ = getattr(dynlib, f"{prefix}openblas_set_num_threads{suffix}", None)
                if get is not None and set_ is not None:
                    self.get, self.set = get, set_
                    break


class OneBlasThread:
    """The re-entrant context manager `one_blas_thread`; see the module docstring.

    Entries are counted process-wide (under a lock), so nested calls (a swing-up stepping its balancer) and
    calls from several Python threads at once change the setting once and restore it once, at the last exit.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._depth = 0
        self._libraries: list[_Library] | None = None
        self._accessors: list[tuple[Callable[[], int | None], Callable[[int], Any]]] = []
        self._restore: list[tuple[Callable[[int], Any], int]] = []

    @property
    def libraries(self) -> list[Any]:
        """threadpoolctl's controllers of the libraries limited (found at the first entry)."""
        return [library.controller for library in self._libraries or []]

    def __enter__(self) -> OneBlasThread:
        with self._lock:
            self._depth += 1
            if self._depth == 1:
                if self._libraries is None:
                    self._libraries = [_Library(library) for library in blas_libraries()]
                    self._accessors = [(library.get, library.set) for library in self._libraries]
                for get, set_ in self._accessors:
                    n = get()
                    if n != 1 and n is not None:
                        set_(1)
                        self._restore.append((set_, n))
        return self

    def __exit__(self, *exc: object) -> None:
        with self._lock:
            self._depth -= 1
            if self._depth == 0 and self._restore:
                for set_, n in self._restore:
                    set_(n)
                self._restore.clear()


#: The package's one instance: ``with one_blas_thread: ...`` runs the block with one BLAS thread.
one_blas_thread = OneBlasThread()
