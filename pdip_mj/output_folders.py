"""Output folders: checked writable as the first step of any work, so a run never ends unable to save."""

from __future__ import annotations

import json
import os
import pathlib
import tempfile

from pdip_mj.errors import InputError

__all__ = ["MANIFEST", "check_claim", "check_writable_dir", "claim", "writable_dir"]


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


#: The file in an output folder that says which runs its outputs belong to and which files they are.
MANIFEST = "outputs.json"


def check_claim(path: str | os.PathLike[str], runs: list[dict], overwrite: bool = False) -> pathlib.Path:
    """``path`` as a folder that can take the outputs of ``runs`` (their `pdip_mj.Run.to_dict`), nothing
    written yet: it is new or empty, or holds outputs of the same runs, or (``overwrite``) of other runs;
    else an `InputError`.  A folder whose files pdip-mj did not list is never written into."""
    out = check_writable_dir(path)
    if not out.is_dir() or not any(out.iterdir()):
        return out
    manifest = out / MANIFEST
    try:
        held = json.loads(manifest.read_text())
        held_runs, held_files = held["runs"], held["files"]
    except (OSError, ValueError, KeyError, TypeError):
        raise InputError(f"output folder {str(out)!r} holds files pdip-mj did not list ({MANIFEST} missing or "
                         "unreadable); use another folder") from None
    if held_runs != runs and not overwrite:
        names = ", ".join(sorted({str(r.get("name") or r.get("controller")) for r in held_runs}))
        raise InputError(f"output folder {str(out)!r} holds the outputs of other runs ({names}); use another "
                         "--out, or --overwrite to replace them whole")
    if not all(isinstance(f, str) and "/" not in f for f in held_files):
        raise InputError(f"{str(manifest)!r} is not a pdip-mj output list; use another folder")
    return out


def claim(path: str | os.PathLike[str], runs: list[dict], files: list[str], overwrite: bool = False) -> pathlib.Path:
    """Make ``path`` the folder of ``runs``' outputs, to be the ``files`` named: `check_claim`, then remove the
    outputs it held (so nothing of another run, or of an earlier command, stays beside the new ones) and list
    the new ones in `MANIFEST`."""
    out = check_claim(path, runs, overwrite)
    writable_dir(out)
    manifest = out / MANIFEST
    if manifest.exists():
        for name in json.loads(manifest.read_text())["files"]:
            (out / name).unlink(missing_ok=True)
    manifest.write_text(json.dumps({"format": 1, "runs": runs, "files": files}, indent=2) + "\n")
    return out
