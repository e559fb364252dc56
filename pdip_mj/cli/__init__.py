"""The ``pdip-mj`` command line (also ``python -m pdip_mj``).

Bad input (`pdip_mj.InputError`) is one line on stderr and exit status 2; no video for want of OpenGL is
exit 3; Ctrl-C or SIGTERM ends the command with one line, exit 130 or 143, leaving no partial file.
Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from typing import Any

from pdip_mj import interrupts
from pdip_mj.cli import listing, model_report, robustness, simulate, sweep
from pdip_mj.cli.simulate import runs_of
from pdip_mj.cli.sweep import sweep_of
from pdip_mj.errors import InputError
from pdip_mj.version import __version__

__all__ = ["build_parser", "main", "runs_of", "sweep_of"]


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand, each from its own module."""
    parser = argparse.ArgumentParser(prog="pdip-mj", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"pdip-mj {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    model_report.add_parsers(sub)
    simulate.add_parsers(sub)
    sweep.add_parser(sub)
    robustness.add_parser(sub)
    listing.add_parsers(sub)
    return parser


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    """A warning as one line on stderr, as the errors are (`warnings.showwarning`'s signature)."""
    print(f"pdip-mj: warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run the command ``argv`` (default the process's arguments); return its exit status."""
    with interrupts.handling():
        parser = None
        show, warnings.showwarning = warnings.showwarning, _show_warning
        try:
            parser = build_parser()
            args = parser.parse_args(argv)
            return int(args.run(args))
        except InputError as error:  # bad input: one clear line, no traceback
            print(f"pdip-mj: error: {error}", file=sys.stderr)
            raise SystemExit(2) from None
        except BrokenPipeError:  # the output piped into a reader that stopped (`| head`): not an error of ours
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 0
        except BaseException:
            # Ctrl-C in a terminal reaches ffmpeg too, so a write may fail before the interrupt is raised here:
            # whatever the order, the cleanup has run and the signal, not its side effect, is what to report.
            if not interrupts.received:
                raise
            signum = interrupts.received.pop(0)
            interrupts.received.clear()
            sys.stderr.write(interrupts.stopped_message(signum))
            raise SystemExit(128 + signum) from None
        finally:
            warnings.showwarning = show
