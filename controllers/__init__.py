"""Controller plug-ins for pdip-mj, installed as ``pdip_mj.controllers``.

``controllers.make(name, **options)`` builds one by name; ``controllers.available()`` lists them, and
``controllers.describe(name)`` gives one's options (`pdip_mj.controllers.registry`).  A controller is a
`Policy`: ``action = controller(time_step)`` with ``name``, ``label`` and ``reset()``; a plain callable works too
(`as_policy`).  Where each part lives: `base` (the `Policy` protocol, `Controller`, `Diagnostics`), `options`
(options as data), `lqr`, `velocity_form` (the paper's OfMPC), `disturbance_form`, `nmpc` (with
`condensed_qp`), `swingup`, `mpc_qp` (the QP the MPCs share), `qp` (its exact solvers), `design` (the offline
maths), `observers`, `presets`, `blas_threads` (one BLAS thread per step).
"""

from pdip_mj.controllers.base import Controller, ControllerOptions, Diagnostics, Policy, as_policy
from pdip_mj.controllers.presets import PRESETS
from pdip_mj.controllers.registry import (
    ENTRY_POINT_GROUP,
    available,
    check,
    describe,
    is_controller_class,
    make,
    options_class,
    untrusted,
)

__all__ = ["ENTRY_POINT_GROUP", "PRESETS", "Controller", "ControllerOptions", "Diagnostics", "Policy", "as_policy",
           "available", "check", "describe", "is_controller_class", "make", "options_class", "untrusted"]
