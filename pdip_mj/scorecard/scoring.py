"""Making scorecards: `Entry` (a controller and its settings, what one card scores), `score` (one card) and
`score_many` (several, through one pool of workers, each into its own folder, resumed from its runs.jsonl);
see `pdip_mj.scorecard`."""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import os
import pathlib
import pickle
import re
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

from pdip_mj import controllers, interrupts, version
from pdip_mj.controllers.base import as_policy
from pdip_mj.controllers.observers import OBSERVERS
from pdip_mj.controllers.registry import is_controller_class
from pdip_mj.errors import InputError
from pdip_mj.frozen import freeze, plain
from pdip_mj.output_folders import SCORE, SCORES
from pdip_mj.progress import progress_bar
from pdip_mj.run_description import Run
from pdip_mj.scorecard.card import MAX_ERRORS, Scorecard, tally
from pdip_mj.scorecard.files import write_card
from pdip_mj.scorecard.folders import check_marker, read_log, write_marker
from pdip_mj.scorecard.protocol import PROTOCOL_VERSION, STANDARD, Case, Protocol, cases, check_task
from pdip_mj.scorecard.runs import score_run
from pdip_mj.sweep.executors import executor, jobs_of
from pdip_mj.sweep.grid import MAX_RUNS, check_preset
from pdip_mj.sweep.storage import RunLog

__all__ = ["LOG", "Entry", "score", "score_many"]

#: A card folder's finished runs, one line each (as a sweep's).
LOG = "runs.jsonl"


@dataclasses.dataclass(frozen=True)
class Entry:
    """A controller and its settings: what one card scores (and one row of a leaderboard).

    controller: a registered name (`pdip_mj.controllers.available`) or ``"module:Class"``.  preset: one of its
    presets (`pdip_mj.controllers.PRESETS`), or None.  options: its options over the preset's (``{"N": 20}``).
    observer, observer_options: its state estimate, as `pdip_mj.Run` takes them.  Checked when made.
    """

    controller: str
    preset: str | None = None
    options: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    observer: str | None = None
    observer_options: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.controller, str) or not self.controller:
            raise InputError(f"a scorecard's controller is a name, 'module:Class' or a controller object, got "
                             f"{self.controller!r}")
        controllers.describe(self.controller)  # an unknown name: InputError listing the registered ones
        if isinstance(self.options, Mapping) and "preset" in self.options:  # --option preset=NAME: the same
            if self.preset is not None:
                raise InputError("the preset is given as preset= and among the options; give it once")
            object.__setattr__(self, "preset", self.options["preset"])
            object.__setattr__(self, "options", {k: v for k, v in self.options.items() if k != "preset"})
        if self.preset is not None:
            if not isinstance(self.preset, str):
                raise InputError(f"preset must be a preset's name, got {self.preset!r}")
            check_preset([self.controller], {"preset": self.preset})
        if not isinstance(self.options, Mapping):
            raise InputError(f"options must be a dict of controller options, got {self.options!r}")
        object.__setattr__(self, "options", freeze("options", self.options))
        if self.observer is not None and self.observer not in OBSERVERS:
            raise InputError(f"unknown observer {self.observer!r}; observers: {', '.join(OBSERVERS)}")
        if self.observer_options is not None:
            if not isinstance(self.observer_options, Mapping):
                raise InputError(f"observer_options must be a dict, got {self.observer_options!r}")
            object.__setattr__(self, "observer_options", freeze("observer_options", self.observer_options))

    def run(self, task: str) -> Run:
        """The `Run` that carries this entry's controller on ``task`` (checked: its options by the controller)."""
        options = {**({"preset": self.preset} if self.preset else {}), **self.options}
        return Run(self.controller, options=options, observer=self.observer, observer_options=self.observer_options,
                   task=task)

    def command(self, task: str) -> str:
        """The ``pdip-mj score`` command line of this entry on ``task`` (less --out and --jobs)."""
        words = ["pdip-mj score", self.controller, "--task", task]
        if self.preset:
            words += ["--preset", self.preset]
        words += [f"--option {k}={_literal(v)}" for k, v in self.options.items()]
        if self.observer:
            words += ["--observer", self.observer]
        words += [f"--observer-option {k}={_literal(v)}" for k, v in (self.observer_options or {}).items()]
        return " ".join(words)

    @property
    def text(self) -> str:
        """``ofmpc:robust``, ``ofmpc:robust delay=0.05``, ``swingup+ekf``: how a leaderboard names it."""
        head = self.controller + (f":{self.preset}" if self.preset else "") + \
            (f"+{self.observer}" if self.observer else "")
        return " ".join([head] + [f"{k}={_literal(v)}" for k, v in self.options.items()] +
                        [f"observer.{k}={_literal(v)}" for k, v in (self.observer_options or {}).items()])

    @property
    def folder(self) -> str:
        """Its card's folder within a folder of several: the text, awkward characters as '-'."""
        return re.sub(r"[^A-Za-z0-9._=,+-]", "-", self.text.replace(" ", "_")).lstrip(".") or "card"

    def identity(self) -> dict[str, Any]:
        """What the entry is, as JSON data: controller, preset, options, observer and its options."""
        return {"controller": self.controller, "preset": self.preset, "options": plain(self.options),
                "observer": self.observer, "observer_options": plain(self.observer_options)}


def _literal(value: Any) -> str:
    """An option's value as ``--option`` reads it back: a Python literal without spaces, or text as itself where it
    reads back as that text (``balancer=ofmpc``)."""
    value = plain(value)
    if isinstance(value, str) and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.:-]*", value) and value not in (
            "None", "True", "False"):
        return value
    return repr(value).replace(" ", "")


@dataclasses.dataclass
class _Card:
    """One card being made: its entry (or object), task, folder, cases and keys."""

    entry: Entry | None
    task: str
    out: pathlib.Path | None
    blob: bytes | None
    name: str
    label: str
    settings: dict[str, Any] | None
    cases: list[Case]
    keys: list[str]

    def identity(self) -> dict[str, Any]:
        if self.entry is not None:
            return {"task": self.task, **self.entry.identity()}
        return {"task": self.task, "controller": self.name, "object": _digest(self.blob or b"")}


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def _key(run: Run, blob: bytes | None) -> str:
    """A run's identity in runs.jsonl: every fact of the run (and the controller object's bytes)."""
    text = json.dumps([PROTOCOL_VERSION, run.to_dict(), None if blob is None else _digest(blob)], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def as_entry(controller: Any, preset: str | None = None, options: Mapping[str, Any] | None = None,
             observer: str | None = None, observer_options: Mapping[str, Any] | None = None) -> Entry | Any:
    """``controller`` as an `Entry` (a name; a controller class importable as ``module:Class``), or the controller
    object itself (any other callable), which then takes no preset or options."""
    if isinstance(controller, Entry):
        if preset is not None or options or observer is not None or observer_options is not None:
            raise InputError("an Entry carries its own preset, options and observer: give them to the Entry")
        return controller
    if inspect.isclass(controller):
        if not is_controller_class(controller):
            raise InputError(f"{controller.__qualname__} is not a controller class (a class with __call__(time_step) "
                             "and reset(), or a pdip_mj.controllers.Controller)")
        controller = f"{controller.__module__}:{controller.__qualname__}"
    if isinstance(controller, str):
        return Entry(controller, preset, options or {}, observer, observer_options)
    if not callable(controller):
        raise InputError(f"a scorecard's controller is a name, 'module:Class', a controller class or a controller "
                         f"object, got {type(controller).__name__}")
    if preset is not None or options or observer is not None or observer_options is not None:
        raise InputError("a controller object comes with its settings: give preset, options and observer to a "
                         "controller named by text instead")
    return controller


def _prepare(entry: Entry | Any, task: str, protocol: Protocol, out: pathlib.Path | None) -> _Card:
    """A card's cases, keys, label and settings, every run checked and the controller built once (a bad option is
    refused here, before any folder is made)."""
    task = check_task(task)
    if isinstance(entry, Entry):
        base = entry.run(task)
        policy = base.make_controller()
        blob = None
    else:
        policy = as_policy(entry)
        try:
            blob = pickle.dumps(entry)
        except Exception as error:  # pickling calls the object's own code: any failure is the object's
            raise InputError(f"the controller object {policy.name!r} cannot be sent to a run (pickled): "
                             f"{type(error).__name__}: {error}; give its class as 'module:Class' instead") from None
        base = Run(str(policy.name), options=None, task=task)
    settings = getattr(policy, "settings", None)
    settings = json.loads(json.dumps(plain(settings), default=str)) if isinstance(settings, Mapping) else None
    made = cases(base, protocol)
    return _Card(entry if isinstance(entry, Entry) else None, task, out, blob, str(policy.name), str(policy.label),
                 settings, made, [_key(c.run, blob) for c in made])


def score(controller: Any, task: str = "balance", *, preset: str | None = None,
          options: Mapping[str, Any] | None = None, observer: str | None = None,
          observer_options: Mapping[str, Any] | None = None, out: str | os.PathLike[str] | None = None,
          jobs: int = 1, scheduler: str | None = None, progress: bool = False,
          protocol: Protocol = STANDARD) -> Scorecard:
    """The scorecard of ``controller`` on ``task`` (``"balance"`` or ``"swingup"``): see `pdip_mj.scorecard`.

    controller: a registered name, ``"module:Class"``, a controller class, or a controller object (called as a
    `pdip_mj.controllers.Policy`; sent to each run as a pickled copy, so every run starts from the object as
    given).  preset, options, observer, observer_options: a named controller's settings, as
    `pdip_mj.controllers.make` takes them.  out: a folder to write the card into (scores.json, scores.csv,
    runs.csv, score.png) and to resume from (its runs.jsonl); None: nothing is written.  jobs: local worker
    processes; scheduler: a Dask scheduler's address instead.  protocol: `STANDARD` (the default: the only
    one a leaderboard takes) or another `Protocol` (`QUICK`: a first look).
    """
    entry = as_entry(controller, preset, options, observer, observer_options)
    return score_many([(entry, task, out)], jobs, scheduler, progress, protocol)[0]


def score_many(cards: Sequence[tuple[Entry | Any, str, str | os.PathLike[str] | None]], jobs: int = 1,
               scheduler: str | None = None, progress: bool = False, protocol: Protocol = STANDARD,
               parent: tuple[pathlib.Path, dict[str, Any]] | None = None, plot: bool = True) -> list[Scorecard]:
    """The cards of several (entry, task, folder or None), their runs through one pool of workers; every input
    and every folder checked before anything is written.  parent: (a folder, its marker's contents) holding the
    cards' folders (`pdip_mj.output_folders.SCORES`), checked and marked with them."""
    jobs = jobs_of(jobs)
    if not isinstance(protocol, Protocol):
        raise InputError(f"protocol must be a pdip_mj.scorecard.Protocol, got {type(protocol).__name__}")
    if not cards:
        raise InputError("no controller to score")
    outs = [None if out is None else pathlib.Path(out) for _, _, out in cards]
    named = [o.resolve() for o in outs if o is not None]
    if len(set(named)) != len(named):
        raise InputError("two scorecards given the same folder")
    prepared = [_prepare(entry, task, protocol, out) for (entry, task, _), out in zip(cards, outs)]
    total = len({k for card in prepared for k in card.keys})
    if total > MAX_RUNS:
        raise InputError(f"these scorecards are {total:,} runs; at most {MAX_RUNS:,} run at once")
    if parent is not None:
        check_marker(parent[0], SCORES, parent[1], "scorecards")
    for card in prepared:
        if card.out is not None:
            check_marker(card.out, SCORE, _card_marker(card), "a scorecard")
    runner = executor(jobs, scheduler, score_run)  # an unreachable scheduler is refused before anything is written
    done: dict[str, dict] = {}
    logs: dict[pathlib.Path, RunLog] = {}
    stale: dict[str, set[str]] = {}
    try:
        if parent is not None:
            write_marker(parent[0], SCORES, parent[1], stale)
        for card in prepared:
            if card.out is not None:
                write_marker(card.out, SCORE, _card_marker(card), stale)
                rows, others = read_log(card.out / LOG)
                mine = set(card.keys)
                done.update({k: v for k, v in rows.items() if k in mine})
                if others:
                    stale.setdefault(str(card.out), set()).update(others)
                logs[card.out] = RunLog(card.out / LOG)
        if stale:  # one line for every folder
            first = next(iter(stale))
            where = repr(first) if len(stale) == 1 else f"{len(stale)} folders (e.g. {first!r})"
            warnings.warn(f"{where}: runs made by {', '.join(sorted(set().union(*stale.values())))} are computed "
                          f"again by pdip-mj {version.__version__} (scorecard protocol {PROTOCOL_VERSION}), never "
                          "mixed with its own", stacklevel=2)
        folders = [card.out for card in prepared if card.out is not None]
        if folders:
            where = str(parent[0] if parent is not None else folders[0] if len(folders) == 1 else "each card's folder")
            interrupts.keep(f"the runs finished are kept in {where}: the same command resumes")
        _compute(prepared, done, logs, runner, progress)
    finally:
        for log in logs.values():
            log.close()
        runner.close()
    out = []
    for card in prepared:
        result = _scorecard(card, [done[k] for k in card.keys], protocol)
        if card.out is not None:
            write_card(card.out, result, card.cases, [done[k] for k in card.keys], plot)
        out.append(result)
    return out


def _compute(prepared: list[_Card], done: dict[str, dict], logs: dict[pathlib.Path, RunLog], runner: Any,
             progress: bool) -> None:
    """Run what is missing, each distinct run once, appending each row to the log of every card that has it."""
    where: dict[str, list[pathlib.Path]] = {}
    todo: dict[str, dict] = {}
    for card in prepared:
        for key, case in zip(card.keys, card.cases):
            if card.out is not None:
                folders = where.setdefault(key, [])
                if card.out not in folders:
                    folders.append(card.out)
            if key not in done and key not in todo:
                todo[key] = {"key": key, "run": case.run, "policy": card.blob}
    total = len({k for card in prepared for k in card.keys})
    bar = progress_bar(total, progress, "score", "run")
    bar.update(total - len(todo))

    try:
        for key, row in runner.results(iter(todo.items())):
            done[key] = row
            for folder in where.get(key, []):
                logs[folder].append(row)
            bar.update(1)
    finally:
        bar.close()


def _scorecard(card: _Card, rows: list[dict], protocol: Protocol) -> Scorecard:
    entry = card.entry
    unique = {k: r for k, r in zip(card.keys, rows)}
    errors = [r["error"] for r in unique.values() if r["error"] is not None]
    texts: dict[str, int] = {}
    for text in errors:
        texts[text] = texts.get(text, 0) + 1
    return Scorecard(task=card.task, controller=entry.controller if entry is not None else card.name,
                     label=card.label, preset=entry.preset if entry is not None else None,
                     options=plain(entry.options) if entry is not None else None,
                     observer=entry.observer if entry is not None else None,
                     observer_options=plain(entry.observer_options) if entry is not None else None,
                     settings=card.settings, command=entry.command(card.task) if entry is not None else None,
                     protocol=protocol.as_dict(), pdip_mj=version.__version__, runs=len(unique), errors=len(errors),
                     error_texts=tuple(list(texts.items())[:MAX_ERRORS]),
                     criteria=tally(card.cases, rows, card.task, protocol))


def _card_marker(card: _Card) -> dict[str, Any]:
    return {"card": card.identity()}
