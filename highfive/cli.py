"""What the command-line tools share: one-line argument errors and exit codes.

A bottom-layer module (it imports nothing of the package), so that library modules with
a ``main()`` of their own (the diagram, the C-space figure) use it too.

Exit status of every tool: 0 success, 2 misuse or bad input (one line on stderr, no
traceback), 3 when the work ran but did not succeed (e.g. a mission unsolved).
"""

from __future__ import annotations

import argparse
import sys

EXIT_OK = 0
EXIT_SOLVED = EXIT_OK
EXIT_BAD_INPUT = 2
EXIT_UNSOLVED = 3


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit status 2)."""

    def error(self, message: str):
        print(f"error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def fail(message: str) -> int:
    """Print ``error: message`` on stderr; returns :data:`EXIT_BAD_INPUT`."""
    print(f"error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT
