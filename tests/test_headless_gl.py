"""The OpenGL backend choice (`pdip_mj.headless_gl`): headless by default, and never in the way of another GL user.

Each case that depends on import order or the environment runs in a fresh interpreter.
"""

import os
import subprocess
import sys

import pytest

from pdip_mj import headless_gl

RENDER = ("env = pdip_mj.load(); env.reset(); "
          "print(os.environ.get('MUJOCO_GL'), env.physics.render(48, 64, camera_id='fixed').mean())")


def _python(code: str, **env_changes) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY",
                                                             "WAYLAND_DISPLAY", "MUJOCO_EGL_DEVICE_ID")}
    env.update(env_changes)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)


@pytest.mark.parametrize("requested, egl, osmesa, chosen", [
    (None, None, None, "egl"),
    (None, "no EGL device", None, "osmesa"),
    (None, "no EGL device", "libOSMesa not installed", "disable"),
    ("osmesa", None, "libOSMesa not installed", "disable"),
    ("glfw", "no EGL device", "libOSMesa not installed", "glfw"),
])
def test_backend_choice(monkeypatch, requested, egl, osmesa, chosen):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delitem(sys.modules, "dm_control.mujoco")  # as if dm_control were not imported yet
    monkeypatch.setattr(headless_gl, "_PROBES", {"egl": lambda: egl, "osmesa": lambda: osmesa})
    monkeypatch.setattr(headless_gl, "_rebind_mujoco", lambda backend: None)  # this process's mujoco stays as it is
    for name in ("problem", "requested"):
        monkeypatch.setattr(headless_gl, name, getattr(headless_gl, name))
    if requested is None:
        monkeypatch.delenv("MUJOCO_GL", raising=False)
    else:
        monkeypatch.setenv("MUJOCO_GL", requested)
    headless_gl.configure()
    assert os.environ["MUJOCO_GL"] == chosen
    assert (headless_gl.problem is not None) == (chosen == "disable")
    if chosen == "disable":
        message = str(headless_gl.unavailable())
        assert "MUJOCO_GL" in message and "libegl1 libgl1-mesa-dri" in message and "libosmesa6" in message


def test_a_failed_probe_leaves_an_imported_dm_control_alone(monkeypatch):
    """dm_control already chose its renderer on import: MUJOCO_GL is not changed under it, the reason is kept."""
    monkeypatch.setattr(headless_gl, "_PROBES", {"egl": lambda: "no EGL device", "osmesa": lambda: None})
    for name in ("problem", "requested"):
        monkeypatch.setattr(headless_gl, name, getattr(headless_gl, name))
    monkeypatch.setenv("MUJOCO_GL", "egl")
    assert "dm_control.mujoco" in sys.modules
    headless_gl.configure()
    assert os.environ["MUJOCO_GL"] == "egl" and headless_gl.problem == "egl: no EGL device"


def test_importing_mujoco_first_still_renders_headless():
    """``import mujoco`` ahead of ``pdip_mj`` (isort order) binds mujoco to GLFW; the package re-binds it."""
    code = ("import mujoco, pdip_mj; r = mujoco.Renderer(pdip_mj.build_model(), 48, 64); d = mujoco.MjData(r.model); "
            "mujoco.mj_forward(r.model, d); r.update_scene(d, 'fixed'); print(r.render().mean())")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr
    assert float(result.stdout) > 30


@pytest.mark.parametrize("first", ["dm_control.mujoco", "shimmy"])
def test_another_gl_user_imported_first_keeps_rendering(first):
    """dm_control (or shimmy, which imports it) opens its EGL display on import; the probe must not close it."""
    result = _python(f"import os, {first}, pdip_mj; {RENDER}", MUJOCO_GL="egl")
    assert result.returncode == 0, result.stderr[-2000:]
    backend, mean = result.stdout.split()
    assert backend == "egl" and float(mean) > 30


def test_a_desktop_session_keeps_glfw():
    """With a display and MUJOCO_GL unset, nothing is forced: MuJoCo's GLFW default (and dm_control.viewer) stand."""
    result = _python("import os, pdip_mj; print(os.environ.get('MUJOCO_GL'))", DISPLAY=":0")
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["None"]


def test_the_users_backend_is_kept():
    result = _python("import os, pdip_mj; print(os.environ.get('MUJOCO_GL'))", MUJOCO_GL="glfw")
    assert result.stdout.split() == ["glfw"]


def test_egl_device_id_is_honoured():
    ok = _python("import os, pdip_mj; print(os.environ['MUJOCO_GL'], pdip_mj.headless_gl.problem)",
                 MUJOCO_GL="egl", MUJOCO_EGL_DEVICE_ID="0")
    assert ok.stdout.split() == ["egl", "None"]
    bad = _python("import os, pdip_mj; print(os.environ['MUJOCO_GL']); print(pdip_mj.headless_gl.problem)",
                  MUJOCO_GL="egl", MUJOCO_EGL_DEVICE_ID="99")
    backend, reason = bad.stdout.splitlines()
    assert backend == "disable" and "MUJOCO_EGL_DEVICE_ID=99" in reason
