"""MuJoCo's system-identification toolbox, `mujoco.sysid` (the ``sysid`` extra: ``pip install 'pdip-mj[sysid]'``).

``import mujoco.sysid`` succeeds without the extra's dependencies and then exports nothing; `require` says so in
one line instead of an ``AttributeError`` deep inside a fit.
"""

from __future__ import annotations

from mujoco import sysid

from pdip_mj.errors import InputError

__all__ = ["AVAILABLE", "require", "sysid"]

#: Whether `mujoco.sysid` has what a fit uses (its ``Parameter``, ``calculate_intervals`` and report builder).
AVAILABLE = all(hasattr(sysid, name) for name in ("Parameter", "ParameterDict", "calculate_intervals",
                                                   "apply_param_modifiers_spec"))


def require() -> None:
    """An `InputError` unless `mujoco.sysid` is usable."""
    if not AVAILABLE:
        raise InputError("identification needs MuJoCo's system-identification toolbox with its dependencies: "
                         "pip install 'pdip-mj[sysid]' (it pulls mujoco[sysid])")
