"""Output folders: checked writable as the first step of any work, so a run never ends unable to save; each
holds one kind of output (a run's or a comparison's, a sweep, a robustness report, a scorecard or several) and
nothing else of ours; a run's outputs are written aside and moved in whole (`staged`), so an interrupted command
leaves the folder as it was."""

from __future__ import annotations

import contextlib
import json
import os
import pathlib
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from typing import Any

from pdip_mj import interrupts
from pdip_mj.errors import InputError

__all__ = ["IDENTIFICATION", "KINDS", "MANIFEST", "REPORT", "SCORE", "SCORES", "SWEEP", "Staging", "check_claim",
           "check_kind", "check_writable_dir", "staged", "writable_dir"]


def check_writable_dir(path: str | os.PathLike[str]) -> pathlib.Path:
    """``path`` as a folder that exists and is writable, or could be created; nothing is created here."""
    out = pathlib.Path(path)
    existing = _existing(out)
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


def _existing(path: pathlib.Path) -> pathlib.Path:
    """``path`` or its nearest ancestor that exists."""
    return next((p for p in (path, *path.parents) if p.exists()), pathlib.Path("."))


#: The file in a run's output folder that says which runs its outputs belong to and which files they are.
MANIFEST = "outputs.json"
#: The file that describes a sweep's folder (`pdip_mj.sweep.storage`).
SWEEP = "sweep.json"
#: The file that marks a robustness report's folder (`pdip_mj.robustness`).
REPORT = "robustness.json"
#: The file that marks a scorecard's folder, and a folder of several scorecards or a leaderboard (`pdip_mj.scorecard`).
SCORE, SCORES = "scorecard.json", "scorecards.json"
#: The file that marks an identification's folder (`pdip_mj.identification.report`).
IDENTIFICATION = "identification.json"
#: The file that marks each kind of output folder, and what the kind is called.
KINDS = {MANIFEST: "a run's outputs", SWEEP: "a sweep", REPORT: "a robustness report", SCORE: "a scorecard",
         SCORES: "scorecards (several, or a leaderboard)", IDENTIFICATION: "an identification"}


def check_kind(path: str | os.PathLike[str], marker: str) -> pathlib.Path:
    """``path`` as a folder that can hold the output kind ``marker`` names (a key of `KINDS`): new, empty, or
    holding that kind already; one holding another kind, or files pdip-mj did not write, is an `InputError`."""
    out = check_writable_dir(path)
    if not out.is_dir() or not any(out.iterdir()) or (out / marker).exists():
        return out
    held = next((what for name, what in KINDS.items() if (out / name).exists()), None)
    if held is not None:
        raise InputError(f"output folder {str(out)!r} holds {held}, not {KINDS[marker]}; use another folder")
    raise InputError(f"output folder {str(out)!r} holds files pdip-mj did not write ({KINDS[marker]} is marked by "
                     f"{marker}); use another folder")


def check_claim(path: str | os.PathLike[str], runs: list[dict], files: Sequence[str], settings: Any = None,
                overwrite: bool = False) -> pathlib.Path:
    """``path`` as a folder that can take the ``files`` of ``runs`` (their `pdip_mj.Run.to_dict`) made with
    ``settings`` (JSON data: a band, a hold), nothing written yet, else an `InputError`.  It is new or empty, or
    holds the outputs of the same command (the same runs, the same settings, no file that would not be written
    again), or (``overwrite``) of another.  A folder that pdip-mj did not make is never written into, and a file
    pdip-mj did not list there is never replaced."""
    if not isinstance(overwrite, bool):
        raise InputError(f"overwrite must be True or False, got {overwrite!r}")
    out = check_kind(path, MANIFEST)
    if not out.is_dir() or not any(out.iterdir()):
        return out
    manifest = out / MANIFEST
    try:
        held = json.loads(manifest.read_text())
        held_runs, held_files = held["runs"], held["files"]
        assert all(isinstance(f, str) and f == pathlib.Path(f).name != ".." for f in held_files)
    except (OSError, ValueError, KeyError, TypeError, AssertionError):
        raise InputError(f"{str(manifest)!r} is not a pdip-mj output list; use another folder") from None
    theirs = sorted(set(files) & {p.name for p in out.iterdir()} - set(held_files) - {MANIFEST})
    if theirs:
        raise InputError(f"output folder {str(out)!r} holds {', '.join(theirs)}, which pdip-mj did not list; "
                         "use another folder")
    if overwrite:
        return out
    if held_runs != runs:
        names = ", ".join(sorted({str(r.get("name") or r.get("controller")) for r in held_runs}))
        raise InputError(f"output folder {str(out)!r} holds the outputs of other runs ({names}); use another "
                         "--out, or --overwrite to replace them whole")
    lost = sorted(set(held_files) - set(files))
    if held.get("settings") != json.loads(json.dumps(settings)) or lost:
        why = f"{', '.join(lost)}, which this command would not write again" if lost else \
            f"other settings ({held.get('settings')})"
        raise InputError(f"output folder {str(out)!r} holds this run's outputs with {why}; use another --out, or "
                         "--overwrite to replace them whole")
    return out


class Staging:
    """Where `staged` has a command write its outputs: ``folder`` for the files of the output folder, and
    `beside` for a file elsewhere (a video)."""

    def __init__(self, out: pathlib.Path, files: Sequence[str]) -> None:
        self.out = out
        #: The files to move in.
        self.files = list(files)
        self.folder = pathlib.Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=_existing(out.parent)))
        self._beside: dict[pathlib.Path, pathlib.Path] = {}

    def beside(self, final: str | os.PathLike[str]) -> pathlib.Path:
        """Where to write the file that is to become ``final`` (outside the output folder): a hidden file beside
        it, moved to ``final`` with the folder's files (if it was written)."""
        final = pathlib.Path(final)
        temp = final.with_name(f".{final.stem}.staged-{os.getpid()}{final.suffix}")
        self._beside[final] = temp
        return temp

    def drop(self, name: str) -> None:
        """Do not write ``name`` after all (a video that could not be rendered)."""
        self.files.remove(name)

    def _commit(self, runs: list[dict], settings: Any) -> None:
        out, files = self.out, self.files
        with interrupts.deferred():  # done whole, or (killed outright) the old folder with some new files
            out.mkdir(parents=True, exist_ok=True)
            manifest = out / MANIFEST
            if manifest.exists():
                for name in set(json.loads(manifest.read_text())["files"]) - set(files):
                    (out / name).unlink(missing_ok=True)
            for name in files:
                shutil.move(self.folder / name, out / name)
            listed = self.folder / MANIFEST
            listed.write_text(json.dumps({"format": 2, "runs": runs, "settings": settings, "files": list(files)},
                                         indent=2) + "\n")
            shutil.move(listed, manifest)
            for final, temp in self._beside.items():
                if temp.exists():
                    os.replace(temp, final)
            interrupts.keep("its outputs were all written")

    def _discard(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)
        for temp in self._beside.values():
            temp.unlink(missing_ok=True)


@contextlib.contextmanager
def staged(path: str | os.PathLike[str], runs: list[dict], files: Sequence[str], settings: Any = None,
           overwrite: bool = False) -> Iterator[Staging]:
    """Write the ``files`` of ``runs`` into the output folder ``path`` whole: checked (`check_claim`), written
    into ``Staging.folder`` (a hidden sibling), then moved in, replacing what the folder held of ours (and listed
    in `MANIFEST`) with signals held back.  Whatever stops the writing (an error, Ctrl-C) leaves ``path`` as it
    was and removes what was written."""
    out = check_claim(path, runs, files, settings, overwrite)
    stage = Staging(out, files)
    try:
        yield stage
        missing = [name for name in stage.files if not (stage.folder / name).is_file()]
        if missing:
            raise RuntimeError(f"the outputs {missing} were not written")
        stage._commit(runs, settings)
    finally:
        stage._discard()
