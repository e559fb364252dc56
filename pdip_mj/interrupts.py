"""Ctrl-C and SIGTERM in the ``pdip-mj`` command line: one line on stderr saying what was kept, and exit 130
or 143.

Importing the package (mujoco, dm_control, numpy) takes about a second before the command's own handlers are
installed (`handling`).  So ``import pdip_mj`` calls `install_early` first: in a ``pdip-mj`` process only (the
console script, or ``python -m pdip_mj``; not its worker processes), a signal before the command starts prints
the line and ends the process at once (nothing has been written yet); any other process keeps Python's own
handling.  Python itself runs for about 70 ms before it imports the package: a signal then is Python's (a
``KeyboardInterrupt`` or a silent exit), as for any program.  While a command runs, `handling` makes a signal
raise `Signalled` where the process is, so that every ``finally`` runs (no partial video, no half-written
file) before the command reports it.  `deferred` holds signals back while outputs are moved into place, and
`keep` says what an interrupted command keeps (default: nothing).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Iterator
from types import FrameType
from typing import NoReturn

__all__ = ["SIGNALS", "Signalled", "deferred", "handling", "install_early", "is_command_line", "keep", "received",
           "stopped_message"]

#: The signals the command line stops on.
SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: The signals received under `handling`, first first (a signal's side effect, a broken pipe to ffmpeg, may be
#: what the command sees first: the signal is what to report).
received: list[int] = []
#: What an interrupted command keeps, as `stopped_message` says it (`keep`).
_kept = ["no partial output was kept"]


def keep(what: str) -> None:
    """Say ``what`` an interrupted command keeps from now on (e.g. a sweep's finished runs)."""
    _kept[0] = what


class Signalled(KeyboardInterrupt):
    """SIGINT or SIGTERM, raised where the process is (``signum`` is the signal's number)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def stopped_message(signum: int) -> str:
    """The one line a command stopped by signal ``signum`` prints: the signal and what was kept."""
    return f"pdip-mj: stopped by {signal.Signals(signum).name}; {_kept[0]}\n"


def is_command_line() -> bool:
    """This process is the ``pdip-mj`` command (its console script, or ``python -m pdip_mj``), not one of its
    worker processes (which inherit its arguments)."""
    argv = list(getattr(sys, "orig_argv", [sys.executable, *sys.argv]))  # a spawned worker's own, not the copy
    named = os.path.basename(argv[1] if len(argv) > 1 else "") == "pdip-mj" or argv[1:3] == ["-m", "pdip_mj"]
    return named and multiprocessing.parent_process() is None


def _exit_at_once(signum: int, frame: FrameType | None) -> NoReturn:
    os.write(2, stopped_message(signum).encode())
    os._exit(128 + signum)


def install_early() -> None:
    """In a ``pdip-mj`` process, end it with one line on a signal until the command's own handling starts."""
    if is_command_line():
        for sig in SIGNALS:
            signal.signal(sig, _exit_at_once)


def _raise(signum: int, frame: FrameType | None) -> NoReturn:
    received.append(signum)
    raise Signalled(signum)


@contextlib.contextmanager
def handling() -> Iterator[None]:
    """Within it, SIGINT and SIGTERM raise `Signalled`; the handlers before it are restored after."""
    previous = {sig: signal.signal(sig, _raise) for sig in SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """SIGINT and SIGTERM received within it act when it ends (as the handlers before it say): what it does is
    done whole.  Outside the main thread, where handlers cannot be changed, it defers nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, frame: held.append(signum)) for sig in SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if held:
            signal.raise_signal(held[0])
