"""The wheel: built in isolation, one top-level import name, and it works from a normal install."""

import os
import pathlib
import shutil
import subprocess
import sys
import venv
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

SMOKE = """
import numpy as np, pdip_mj
from pdip_mj import controllers
path = pdip_mj.model_path()
assert "site-packages" in str(path), path
env = pdip_mj.load(task_kwargs={"initial_state": np.zeros(8)})
env.reset()
assert env.step(np.zeros(2)).reward > 0.99
tr = pdip_mj.simulate(controllers.make("ofmpc"), pdip_mj.paper.X_BAR, duration=0.5)
from pdip_mj.scorecard.board import committed  # the leaderboard every card's score.png draws
assert committed()["standard"]
print("ok", pdip_mj.__version__, tr.summary()["fallback_count"])
"""


def _source_copy(destination: pathlib.Path) -> pathlib.Path:
    """The files git tracks (what a clean clone has), so nothing stale in build/ or elsewhere can be packed."""
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    for name in filter(None, files.decode().split("\0")):
        if (ROOT / name).is_file():
            (destination / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, destination / name)
    return destination


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    src = _source_copy(tmp / "src")
    subprocess.run([sys.executable, "-m", "build", "--wheel", "--outdir", str(tmp / "dist"), str(src)],
                   check=True, capture_output=True)
    (path,) = (tmp / "dist").glob("pdip_mj-*.whl")
    return path


@pytest.mark.slow
def test_wheel_has_one_top_level_name(wheel):
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
        (top_level,) = [n for n in names if n.endswith(".dist-info/top_level.txt")]
        assert archive.read(top_level).decode().split() == ["pdip_mj"]
    roots = {n.split("/")[0] for n in names}
    assert {r for r in roots if not r.endswith(".dist-info")} == {"pdip_mj"}, roots
    for member in ("pdip_mj/py.typed", "pdip_mj/models/pdip.xml", "pdip_mj/controllers/velocity_form.py",
                   "pdip_mj/controllers/observers/linear.py", "pdip_mj/scorecard/protocol.py",
                   "pdip_mj/scorecard/leaderboard.json"):
        assert member in names


@pytest.mark.slow
def test_wheel_installs_and_runs(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    python, cli = env_dir / "bin" / "python", env_dir / "bin" / "pdip-mj"
    subprocess.run([python, "-m", "pip", "install", "--quiet", str(wheel)], check=True)
    clean = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    result = subprocess.run([python, "-c", SMOKE], cwd=tmp_path, env=clean, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split()[0] == "ok" and result.stdout.split()[2] == "0"
    check = subprocess.run([cli, "check-model"], cwd=tmp_path, env=clean, capture_output=True, text=True)
    assert check.returncode == 0, check.stderr
    assert "open-loop poles" in check.stdout
    version = subprocess.run([cli, "--version"], env=clean, capture_output=True, text=True)
    assert version.stdout.strip() == f"pdip-mj {result.stdout.split()[1]}"
    # export-model never writes into the installed package
    installed = next((env_dir / "lib").glob("python*/site-packages/pdip_mj/models/pdip.xml"))
    before = installed.read_bytes()
    export = subprocess.run([cli, "export-model"], cwd=tmp_path, env=clean, capture_output=True, text=True)
    assert export.returncode == 2 and "--out" in export.stderr and "Traceback" not in export.stderr
    assert installed.read_bytes() == before
