"""Ctrl-C and SIGTERM in the ``pdip-mj`` command line: one line on stderr and exit 130 or 143, from the first
instant of the process.

Importing the package (mujoco, dm_control, numpy) takes about a second before the command's own handlers are
installed (`handling`).  So ``import pdip_mj`` calls `install_early` first: in a ``pdip-mj`` process only (the
console script, or ``python -m pdip_mj``), a signal before the command starts prints the line and ends the
process at once (nothing has been written yet); any other process keeps Python's own handling.  While a
command runs, `handling` makes a signal raise `Signalled` where the process is, so that every ``finally``
runs (no partial video, no half-written file) before the command reports it.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Iterator
from types import FrameType
from typing import NoReturn

__all__ = ["SIGNALS", "Signalled", "handling", "install_early", "is_command_line", "received", "stopped_message"]

#: The signals the command line stops on.
SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: The signals received under `handling`, first first (a signal's side effect, a broken pipe to ffmpeg, may be
#: what the command sees first: the signal is what to report).
received: list[int] = []


class Signalled(KeyboardInterrupt):
    """SIGINT or SIGTERM, raised where the process is (``signum`` is the signal's number)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def stopped_message(signum: int) -> str:
    return f"pdip-mj: stopped by {signal.Signals(signum).name}; no partial output was kept\n"


def is_command_line() -> bool:
    """This process is the ``pdip-mj`` command (its console script, or ``python -m pdip_mj``)."""
    argv = getattr(sys, "orig_argv", sys.argv)
    return os.path.basename(sys.argv[0] or "") == "pdip-mj" or list(argv[1:3]) == ["-m", "pdip_mj"]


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
