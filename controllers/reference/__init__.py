"""Reference controllers of the package's ``bench`` extra, registered like the others: ``"converged-nmpc"`` and
``"do-mpc"``, the package NMPC's problem solved to convergence (`converged`, `dompc`; the problem and its model
in CasADi: `problem`), and ``"nmpc-iterated"``, a prototype of the package NMPC iterated (`iterated`).  They
need CasADi and do-mpc (``pip install -e '.[bench]'``); `bench_extra` says so, as an `InputError`, when they are
missing.  ``bench/bench_reference.py`` measures them against the package NMPC.
"""

from __future__ import annotations

from types import ModuleType

from pdip_mj.errors import InputError

__all__ = ["bench_extra"]


def bench_extra() -> ModuleType:
    """`pdip_mj.controllers.reference.problem` (which imports CasADi), else an `InputError` naming the extra."""
    try:
        from pdip_mj.controllers.reference import problem
    except ImportError as error:
        raise InputError(f"the reference controllers need the bench extra ({error.name or error}): "
                         "pip install -e '.[bench]' (CasADi, do-mpc)") from None
    return problem
