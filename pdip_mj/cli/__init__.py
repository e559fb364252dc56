"""The ``pdip-mj`` command line (also ``python -m pdip_mj``).

Bad input (`pdip_mj.InputError`) is one line on stderr and exit status 2; no video for want of OpenGL is
exit 3; Ctrl-C or SIGTERM ends the command with one line, exit 130 or 143, leaving no partial file.
Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import warnings
from typing import Any, NoReturn

from pdip_mj import interrupts
from pdip_mj.cli import identify, listing, model_report, robustness, score, simulate, sweep
from pdip_mj.cli.simulate import runs_of
from pdip_mj.cli.sweep import sweep_of
from pdip_mj.errors import InputError
from pdip_mj.version import __version__

__all__ = ["build_parser", "main", "runs_of", "sweep_of"]


class _Once(argparse._StoreAction):
    """A flag that takes one value: given twice, it is refused (the last would silently win)."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        given = namespace.__dict__.setdefault("given_flags", set())
        if option_string is not None and self.dest in given:
            parser.error(f"{option_string} is given twice; give it once")
        given.add(self.dest)
        super().__call__(parser, namespace, values, option_string)


class Parser(argparse.ArgumentParser):
    """argparse's parser, with one-line errors (an `InputError`, as every other bad input) and single-valued
    flags refused when repeated."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.register("action", "store", _Once)
        self.register("action", None, _Once)

    def error(self, message: str) -> NoReturn:
        raise InputError(f"{self.prog}: {message} (see {self.prog} --help)")


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand, each from its own module."""
    parser = Parser(prog="pdip-mj", description=__doc__.split("\n\n")[0],
                    formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"pdip-mj {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    model_report.add_parsers(sub)
    simulate.add_parsers(sub)
    sweep.add_parser(sub)
    robustness.add_parser(sub)
    score.add_parsers(sub)
    identify.add_parser(sub)
    listing.add_parsers(sub)
    return parser


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    """A warning as one line on stderr, as the errors are (`warnings.showwarning`'s signature)."""
    print(f"pdip-mj: warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run the command ``argv`` (default the process's arguments); return its exit status."""
    try:
        with interrupts.handling():
            status = _command(argv)
            if interrupts.received:  # a signal whose exception a finaliser swallowed: still a stop
                raise interrupts.Signalled(interrupts.received[0])
            return status
    except interrupts.Signalled as stop:  # at the command's edges, outside its own handling
        _stopped(stop.signum)
    except KeyboardInterrupt:  # Python's own, where a handler was not yet ours
        _stopped(signal.SIGINT)


def _command(argv: list[str] | None) -> int:
    show, warnings.showwarning = warnings.showwarning, _show_warning
    try:
        args = build_parser().parse_args(argv)
        return int(args.run(args))
    except InputError as error:  # bad input: one clear line, no traceback
        print(f"pdip-mj: error: {error}", file=sys.stderr)
        raise SystemExit(2) from None
    except BrokenPipeError:  # the output piped into a reader that stopped (`| head`): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except BaseException as error:
        # Ctrl-C in a terminal reaches ffmpeg too, so a write may fail before the interrupt is raised here:
        # whatever the order, the cleanup has run and the signal, not its side effect, is what to report.
        if not interrupts.received or isinstance(error, SystemExit):
            raise
        _stopped(interrupts.received[0])
    finally:
        warnings.showwarning = show


def _stopped(signum: int) -> NoReturn:
    interrupts.received.clear()
    sys.stderr.write(interrupts.stopped_message(signum))
    raise SystemExit(128 + signum) from None
