"""Value types for the commands' argument parsers: a bad value is a usage error (exit 2)."""

from __future__ import annotations

import argparse
import math

__all__ = ["positive_float"]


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
