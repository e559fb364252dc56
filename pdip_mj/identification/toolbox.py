"""MuJoCo's system-identification toolbox, `mujoco.sysid` (the ``sysid`` extra: ``pip install 'pdip-mj[sysid]'``).

Imported on first use, not with the package: ``import mujoco.sysid`` takes about 0.6 s (it loads matplotlib and
scipy.interpolate), which every ``pdip-mj`` command would pay.  Without the extra's dependencies the import
succeeds and exports nothing; `sysid` says so in one line instead of an ``AttributeError`` deep inside a fit.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from pdip_mj.errors import InputError

__all__ = ["USED", "require", "sysid"]

#: What a fit uses of `mujoco.sysid`.
USED = ("Parameter", "ParameterDict", "calculate_intervals", "apply_param_modifiers_spec")


def sysid() -> ModuleType:
    """`mujoco.sysid`, or an `InputError` unless it has what a fit uses (`USED`)."""
    module = importlib.import_module("mujoco.sysid")
    if not all(hasattr(module, name) for name in USED):
        raise InputError("identification needs MuJoCo's system-identification toolbox with its dependencies: "
                         "pip install 'pdip-mj[sysid]' (it pulls mujoco[sysid])")
    return module


def require() -> None:
    """An `InputError` unless `mujoco.sysid` is usable (`sysid`)."""
    sysid()
