"""``pdip-mj identify``: its files, what they are good for, and its one-line errors."""

import json
import subprocess
import sys

import pytest

from pdip_mj import Params
from pdip_mj.cli import main
from pdip_mj.identification import Identification

from .conftest import DELAY, PLANT


def test_identify_writes_params_the_result_and_the_heldout_figure(log_path, tmp_path, capsys):
    out = tmp_path / "fit"
    status = main(["identify", str(log_path), "--fit", "ks", "--input-delay", str(DELAY), "--params",
                   str(_start(tmp_path)), "--holdout", "4", "--out", str(out), "--quiet"])
    assert status == 0
    printed = capsys.readouterr().out
    assert "ks " in printed and f"wrote {out / 'params.json'}" in printed
    assert f"--params {out / 'params.json'} --input-delay 0.01" in printed
    result = Identification.from_json((out / "identification.json").read_text())
    assert result.fit == ("ks",) and result.input_delay == DELAY and not result.delay_fitted
    fitted = Params.from_file(out / "params.json")
    assert fitted == result.params and fitted.M1 == PLANT.M1  # the start's carts, not Table I's
    assert abs(fitted.ks / PLANT.ks - 1) < 0.05  # achieved: 26.965 ± 1.5 N/m for 27 (-0.13 %)
    assert (out / "heldout.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the folder is an identification's: another identification may replace it, a run may not write there
    again = subprocess.run([sys.executable, "-m", "pdip_mj", "simulate", "--duration", "1", "--out", str(out),
                            "--quiet"], capture_output=True, text=True)
    assert again.returncode == 2 and "holds an identification" in again.stderr


def _start(tmp_path):
    """The start: the plant's carts and frictions known, its spring Table I's."""
    path = tmp_path / "start.json"
    path.write_text(json.dumps({"M1": PLANT.M1, "M2": PLANT.M2, "Fc1": PLANT.Fc1, "Fc2": PLANT.Fc2}))
    return path


@pytest.mark.parametrize("args, message", [
    (["missing.csv"], "cannot read log 'missing.csv'"),
    (["LOG", "--fit", "M1,weight"], "cannot fit 'weight'"),
    (["LOG", "--params", "nowhere.json"], "cannot read 'nowhere.json'"),
])
def test_bad_input_is_one_line_and_exit_2(log_path, tmp_path, args, message):
    args = [str(log_path) if a == "LOG" else a for a in args]
    result = subprocess.run([sys.executable, "-m", "pdip_mj", "identify", *args, "--out", str(tmp_path / "o")],
                            capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 2
    assert result.stderr.startswith("pdip-mj: error: ") and message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr


def test_simulate_takes_a_params_json_as_plant_and_as_design_model(tmp_path):
    plant = tmp_path / "params.json"
    plant.write_text(PLANT.to_json())
    assert main(["simulate", "--controller", "lqr", "--params", str(plant), "--design-params", str(plant),
                 "--duration", "1", "--out", str(tmp_path / "run"), "--quiet"]) == 0
    run = json.loads((tmp_path / "run" / "summary.json").read_text())["run"]
    assert Params(**run["params"]) == PLANT and Params(**run["options"]["params"]) == PLANT
    with pytest.raises(SystemExit) as stop:
        main(["simulate", "--design-params", str(plant), "--option", f"params={PLANT.to_json()}", "--duration",
              "1", "--out", str(tmp_path / "twice"), "--quiet"])
    assert stop.value.code == 2
