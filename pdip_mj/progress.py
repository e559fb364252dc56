"""Progress bars for long work (simulating, rendering), shown on a terminal only."""

from __future__ import annotations


def progress_bar(total: int, enabled: bool, desc: str, unit: str):
    """A tqdm bar of ``total`` ``unit``s, or none if not ``enabled``."""
    from tqdm import tqdm

    # disable=None: shown on a terminal only, so logs and CI output stay clean.
    return tqdm(total=total, desc=desc, unit=unit, disable=None if enabled else True, leave=False)
