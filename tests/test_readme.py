"""Every Python snippet in the README runs, verbatim, in the order a reader meets them."""

import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_readme_python_snippets_run(tmp_path):
    snippets = re.findall(r"^```python\n(.*?)^```", (ROOT / "README.md").read_text(), re.S | re.M)
    assert len(snippets) >= 3
    script = tmp_path / "readme.py"
    script.write_text("\n".join(snippets))
    result = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert (tmp_path / "compare.mp4").stat().st_size > 0


def test_the_code_passes_its_ruff_configuration():
    result = subprocess.run([sys.executable, "-m", "ruff", "check", str(ROOT)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout[-3000:]
