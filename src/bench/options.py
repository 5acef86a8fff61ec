"""Command-line value types the benchmarks share: counts that argparse checks as it
parses, so a bad one is a usage error naming the option, not a failure deep in a run."""

from __future__ import annotations

import argparse


def non_negative_int(value: str) -> int:
    number = int(value)
    if number < 0:
        raise argparse.ArgumentTypeError(f"must be ≥ 0, got {number}")
    return number


def positive_int(value: str) -> int:
    number = int(value)
    if number < 1:
        raise argparse.ArgumentTypeError(f"must be ≥ 1, got {number}")
    return number
