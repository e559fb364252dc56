"""Every Python block of the documentation's pages runs, page by page, in the order a reader meets them (the
README's are tests/test_readme.py's)."""

import pathlib
import re
import subprocess
import sys

import pytest

DOCS = pathlib.Path(__file__).resolve().parents[1] / "docs"
PAGES = sorted(p for p in DOCS.rglob("*.md") if "_build" not in p.parts and "```python" in p.read_text())


def test_pages_hold_python_blocks():
    assert {p.relative_to(DOCS).as_posix() for p in PAGES} >= {"getting-started.md", "runs.md", "tasks.md",
                                                                "gymnasium.md", "video.md", "controllers/presets.md"}


@pytest.mark.parametrize("page", PAGES, ids=[p.relative_to(DOCS).as_posix() for p in PAGES])
def test_the_page_python_blocks_run(page, tmp_path):
    blocks = re.findall(r"^```python\n(.*?)^```", page.read_text(), re.S | re.M)
    assert blocks
    script = tmp_path / "page.py"
    script.write_text("\n".join(blocks))
    result = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
