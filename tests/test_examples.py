"""Every script in examples/ runs, as a user would run it, in a fresh folder."""

import pathlib
import subprocess
import sys

import pytest

EXAMPLES = sorted((pathlib.Path(__file__).resolve().parents[1] / "examples").glob("*.py"))


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs(script, tmp_path):
    result = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip()


def test_there_is_an_example_per_use():
    """The gallery's uses: Figs. 4-5, a video, your own controller, a map, a robustness check, the
    swing-up, Gymnasium, the rig and a delay-aware controller, a scorecard, an identification."""
    assert {p.stem for p in EXAMPLES} >= {"simulate_and_plot", "compare_controllers", "plugin_controller",
                                          "sweep_region", "robustness_check", "swingup", "gymnasium_record_video",
                                          "rig_and_delay", "score_controller", "identify_rig"}
