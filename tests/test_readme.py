"""Every command in the README runs, verbatim, in the order a reader meets them: its Python block and the
commands of its command-line block."""

import os
import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_readme_python_snippets_run(tmp_path):
    snippets = re.findall(r"^```python\n(.*?)^```", README, re.S | re.M)
    assert snippets
    script = tmp_path / "readme.py"
    script.write_text("\n".join(snippets))
    result = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert (tmp_path / "compare.mp4").stat().st_size > 0


def test_readme_command_line_block_runs(tmp_path):
    """The block under "From the command line", each command (continuation lines joined, comments dropped) run
    by the shell with this venv's ``pdip-mj`` first on the PATH; the sweep's map and the video are written."""
    block = re.search(r"^## From the command line\n\n```sh\n(.*?)^```", README, re.S | re.M).group(1)
    commands = [re.sub(r"\s+#.*$", "", c, flags=re.M).strip() for c in block.replace("\\\n", " ").splitlines()]
    commands = [c for c in commands if c]
    assert len(commands) >= 4 and all(c.startswith("pdip-mj ") for c in commands)
    env = {**os.environ, "PATH": f"{pathlib.Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    for command in commands:
        result = subprocess.run(command, shell=True, cwd=tmp_path, env=env, capture_output=True, text=True,
                                timeout=300)
        assert result.returncode == 0, f"{command}\n{result.stderr[-3000:]}"
    assert (tmp_path / "out/maps/small/roa.png").stat().st_size > 0
    assert (tmp_path / "out/offsets/ofmpc_vs_nmpc.mp4").stat().st_size > 0


def test_the_code_passes_its_ruff_configuration():
    result = subprocess.run([sys.executable, "-m", "ruff", "check", str(ROOT)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout[-3000:]
