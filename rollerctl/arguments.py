"""The commands' argument parser and value types: a bad argument is one line and exit 2."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import NoReturn

__all__ = ["Parser", "finite_float", "output_dir", "output_file", "positive_float", "positive_int"]


class Parser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` whose errors are one line on stderr, exit code 2.

    argparse's own ``error`` prints the whole usage block before the message; here the
    message names ``--help`` instead (``rollerctl sim: error: argument --radius: ...``).
    """

    def error(self, message: str) -> NoReturn:
        """Print ``PROG: error: MESSAGE (PROG --help)`` on stderr and exit with code 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def positive_float(text: str) -> float:
    """A finite number > 0 (a radius, a mass, a rate, a timeout).

    Raises:
        argparse.ArgumentTypeError: Not a number, not finite, or not > 0.
    """
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def finite_float(text: str) -> float:
    """A finite number (a coordinate).

    Raises:
        argparse.ArgumentTypeError: Not a number, or not finite.
    """
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite")
    return value


def positive_int(text: str) -> int:
    """A whole number > 0 (a count).

    Raises:
        argparse.ArgumentTypeError: Not a whole number, or not > 0.
    """
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a whole number > 0, got {text}")
    return value


def output_dir(text: str) -> Path:
    """A folder to write into: it exists, or its nearest existing parent is a writable folder.

    Raises:
        argparse.ArgumentTypeError: A file is in the way, or the folder cannot be written.
    """
    path = Path(text)
    existing = next(p for p in (path, *path.parents) if p.exists())  # ends at "." or "/"
    if not existing.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: {existing} is not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{text}: {existing} is not writable")
    return path


def output_file(text: str) -> Path:
    """A file to write: not a folder, in an existing writable folder.

    Raises:
        argparse.ArgumentTypeError: The path is a folder, or its folder is missing or read-only.
    """
    path = Path(text)
    folder = path.parent
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder, not a file")
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: no folder {folder}")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{text}: {folder} is not writable")
    return path
