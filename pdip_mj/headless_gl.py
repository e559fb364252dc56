"""Off-screen OpenGL for rendering, chosen ahead of the first import of ``mujoco`` or ``dm_control``.

The choice never overrides the user's and never disturbs another GL user in the process:

* ``MUJOCO_GL`` set: that backend is used.  For ``egl``/``osmesa`` it is probed, only to report why
  it cannot start; if it cannot and dm_control is not imported yet, the process runs with
  ``MUJOCO_GL=disable``, since dm_control imports its renderer eagerly and would fail simulation too.
* ``MUJOCO_GL`` unset in a desktop session (``DISPLAY`` or ``WAYLAND_DISPLAY`` set): left unset, so
  MuJoCo and dm_control use GLFW on the desktop and ``dm_control.viewer`` works.
* ``MUJOCO_GL`` unset without a display: ``egl`` if an EGL device display initialises (on a CPU-only
  machine that is Mesa's llvmpipe; ``MUJOCO_EGL_DEVICE_ID`` picks the device, as in MuJoCo and
  dm_control), else ``osmesa`` if libOSMesa loads, else ``disable``.  If ``mujoco`` was imported first
  (and so picked GLFW, which needs a display), its ``GLContext`` is re-bound to the chosen backend.

The EGL probe initialises a display and never terminates it: EGL displays are shared per device, and
``eglTerminate`` would break the one dm_control opened on import (``EGL_NOT_INITIALIZED``).
Rendering without a backend raises `RenderingUnavailable`, which says why and what to install.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import importlib
import os
import sys

__all__ = ["PACKAGES", "RenderingUnavailable", "configure", "problem", "requested", "unavailable"]

#: Debian/Ubuntu packages that provide each backend.
PACKAGES = {"egl": "libegl1 libgl1-mesa-dri", "osmesa": "libosmesa6"}

_EGL_PLATFORM_DEVICE_EXT = 0x313F
#: The other values of ``MUJOCO_GL`` that MuJoCo's bindings accept on Linux.
_OTHER_BACKENDS = ("glfw", "glx", "disable", "disabled", "off", "false", "0", "enable", "enabled", "on", "true", "1")


class RenderingUnavailable(RuntimeError):
    """No off-screen OpenGL context can be created in this process."""


#: Why no backend is usable in this process (None: not known to be broken).
problem: str | None = None
#: What the user set ``MUJOCO_GL`` to, as `configure` found it (None: unset).
requested: str | None = None


def configure() -> None:
    """Set ``MUJOCO_GL`` to a backend that starts, or to ``disable`` and record `problem` (module docstring)."""
    global problem, requested
    requested = os.environ.get("MUJOCO_GL")
    if requested is not None and requested.lower().strip() not in (*PACKAGES, *_OTHER_BACKENDS):
        # not a value MuJoCo accepts: its import would fail, simulation too; only rendering needs it
        problem = f"MUJOCO_GL={requested} is not a backend MuJoCo knows ({', '.join((*PACKAGES, *_OTHER_BACKENDS))})"
        if "dm_control.mujoco" not in sys.modules:
            os.environ["MUJOCO_GL"] = "disable"
        return
    if requested is not None and requested.lower() not in PACKAGES:
        return  # glfw, glx, disable, ...: the user's choice, not second-guessed
    if requested is None and (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return  # a desktop session: GLFW, MuJoCo's and dm_control's own default
    problems = []
    for backend in (requested.lower(),) if requested else tuple(PACKAGES):
        reason = _PROBES[backend]()
        if reason is None:
            os.environ["MUJOCO_GL"] = backend
            if requested is None and "mujoco" in sys.modules:
                _rebind_mujoco(backend)
            return
        problems.append(f"{backend}: {reason}")
    problem = "; ".join(problems)
    if "dm_control.mujoco" not in sys.modules:  # already imported: its choice stands, rendering will say why
        os.environ["MUJOCO_GL"] = "disable"


def unavailable(detail: str | None = None) -> RenderingUnavailable:
    """The error to raise when a context cannot be created: the cause, ``MUJOCO_GL`` and the packages."""
    if requested:
        set_by = f"MUJOCO_GL={requested}"
    elif os.environ.get("MUJOCO_GL") is None:
        set_by = "MUJOCO_GL unset in a desktop session, so GLFW on the display; set MUJOCO_GL=egl for off-screen"
    else:
        set_by = "MUJOCO_GL unset (tried egl, then osmesa)"
    return RenderingUnavailable(
        f"cannot start off-screen OpenGL ({set_by}): {detail or problem}. "
        f"Install EGL (Debian/Ubuntu: apt-get install {PACKAGES['egl']}) or OSMesa (apt-get install "
        f"{PACKAGES['osmesa']}, then MUJOCO_GL=osmesa)")


def _rebind_mujoco(backend: str) -> None:
    """Point the already-imported mujoco's ``GLContext`` at ``backend`` (what MUJOCO_GL at import selects)."""
    global problem
    try:
        context = importlib.import_module(f"mujoco.{backend}").GLContext
    except ImportError as error:  # PyOpenGL already bound to another platform
        problem = (f"mujoco was imported ahead of pdip_mj with MUJOCO_GL unset, and {backend} cannot be bound in "
                   f"this process ({error}); set MUJOCO_GL={backend} in the environment")
        return
    # Imported here, never at the top: this module must run ahead of mujoco's import, which fixes its GL backend
    # (configure calls this only with mujoco already imported).
    import mujoco
    from mujoco.rendering.classic import gl_context

    gl_context.GLContext = mujoco.GLContext = context


def _egl_problem() -> str | None:
    """None if the EGL device display MuJoCo would use initialises (``MUJOCO_EGL_DEVICE_ID``, else any), else why.

    The display is left initialised: it is the one dm_control and ``mujoco.egl`` get for that device.
    """
    try:
        egl = ctypes.CDLL("libEGL.so.1")
    except OSError as error:
        return f"libEGL.so.1 not loadable ({error})"
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    query, get = (egl.eglGetProcAddress(name) for name in (b"eglQueryDevicesEXT", b"eglGetPlatformDisplayEXT"))
    if not (query and get):
        return "EGL lacks the device extensions"
    query = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p),
                             ctypes.POINTER(ctypes.c_int))(query)
    get = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_uint, ctypes.c_void_p, ctypes.c_void_p)(get)
    devices, count = (ctypes.c_void_p * 16)(), ctypes.c_int()
    if not query(16, devices, ctypes.byref(count)) or count.value == 0:
        return "no EGL device found (is an EGL vendor library such as Mesa's installed?)"
    egl.eglInitialize.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    candidates = list(devices[:count.value])
    chosen = os.environ.get("MUJOCO_EGL_DEVICE_ID")
    if chosen is not None:
        if not (chosen.isdigit() and int(chosen) < count.value):
            return f"MUJOCO_EGL_DEVICE_ID={chosen} but the EGL devices are 0..{count.value - 1}"
        candidates = [candidates[int(chosen)]]
    for device in candidates:
        display = get(_EGL_PLATFORM_DEVICE_EXT, device, None)
        if display and egl.eglInitialize(display, None, None):
            return None
    return f"none of the {len(candidates)} EGL devices tried initialises"


def _osmesa_problem() -> str | None:
    """None if libOSMesa can be loaded, else why not."""
    name = ctypes.util.find_library("OSMesa")
    if name is None:
        return "libOSMesa not installed"
    try:
        ctypes.CDLL(name)
    except OSError as error:
        return f"{name} not loadable ({error})"
    return None


_PROBES = {"egl": _egl_problem, "osmesa": _osmesa_problem}
