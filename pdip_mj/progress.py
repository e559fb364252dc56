"""Progress bars for long work (simulating, rendering), shown on a terminal only."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from tqdm import tqdm

__all__ = ["progress_bar"]


def progress_bar(total: int, enabled: bool, desc: str, unit: str) -> tqdm:
    """A tqdm bar of ``total`` ``unit``s, or none if not ``enabled`` (a disabled bar, whose calls do nothing)."""
    from tqdm import tqdm  # loaded with the first bar: `import pdip_mj` does not need tqdm

    # disable=None: shown on a terminal only, so logs and CI output stay clean.
    return tqdm(total=total, desc=desc, unit=unit, disable=None if enabled else True, leave=False)
