"""The package works from a normal wheel install, not only from an editable checkout."""

import os
import pathlib
import subprocess
import sys
import venv

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

SMOKE = """
import pathlib, numpy as np, pdip_mj
path = pdip_mj.model_path()
assert "site-packages" in str(path), path
assert path.read_text().startswith("<mujoco")
env = pdip_mj.load(task_kwargs={"initial_state": np.zeros(8)})
env.reset()
assert env.step(np.zeros(2)).reward > 0.99
print("ok", path)
"""


@pytest.mark.slow
def test_wheel_installs_and_runs(tmp_path):
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", str(dist), str(ROOT)],
                   check=True)
    (wheel,) = dist.glob("pdip_mj-*.whl")
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    python = env_dir / "bin" / "python"
    subprocess.run([python, "-m", "pip", "install", "--quiet", str(wheel)], check=True)
    clean = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    result = subprocess.run([python, "-c", SMOKE], cwd=tmp_path, env=clean, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("ok")
    check = subprocess.run([env_dir / "bin" / "pdip-mj", "check-model"], cwd=tmp_path, env=clean,
                           capture_output=True, text=True)
    assert check.returncode == 0, check.stderr
    assert "open-loop poles" in check.stdout
