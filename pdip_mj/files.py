"""Output folders: checked writable as the first step of any work, so a run never ends unable to save."""

from __future__ import annotations

import os
import pathlib
import tempfile

from pdip_mj.errors import InputError

__all__ = ["check_writable_dir", "writable_dir"]


def check_writable_dir(path: str | os.PathLike[str]) -> pathlib.Path:
    """``path`` as a folder that exists and is writable, or could be created; nothing is created here."""
    out = pathlib.Path(path)
    existing = next((p for p in (out, *out.parents) if p.exists()), pathlib.Path("."))
    if not existing.is_dir():
        raise InputError(f"cannot write to output folder {str(out)!r}: {str(existing)!r} is a file")
    try:
        with tempfile.NamedTemporaryFile(dir=existing):
            pass
    except OSError as error:
        raise InputError(f"cannot write to output folder {str(out)!r}: {error.strerror or error}") from None
    return out


def writable_dir(path: str | os.PathLike[str]) -> pathlib.Path:
    """``path`` as a folder, created if needed and checked writable."""
    out = check_writable_dir(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(f"cannot write to output folder {str(out)!r}: {error.strerror or error}") from None
    return out
