"""Helpers shared by subcommands: JSON output and clear failures."""

from __future__ import annotations

import json
import sys
from contextlib import contextmanager


class CommandError(Exception):
    """A failure the user can act on: printed as one sentence, exit code `code`."""

    def __init__(self, message: str, code: int = 1):
        super().__init__(message)
        self.code = code


def emit(result, as_json: bool, human: str | None = None) -> None:
    if as_json:
        json.dump(result, sys.stdout, indent=2, default=float)
        sys.stdout.write("\n")
    else:
        print(human if human is not None else json.dumps(result, indent=2, default=float))


@contextmanager
def progress_bar(desc: str, total: int, unit: str = "it", **tqdm_options):
    """A tqdm bar on stderr of `total` steps, driven by the `progress(fraction, message)` callback it yields.

    The core reports 0-1 fractions through such a callback and prints nothing itself; this is
    where the CLI (and the benchmarks) turn them into a bar.
    """
    from tqdm import tqdm  # noqa: PLC0415

    bar = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False, **tqdm_options)

    def progress(fraction: float, _message: str = "") -> None:
        bar.update(max(round(fraction * total) - bar.n, 0))

    try:
        yield progress
    finally:
        bar.close()


STDIN = "-"
_stdin_taken: list[str] = []


def stdin_bytes(what: str, max_bytes: int) -> bytes:
    """Standard input, for a file argument given as `-`; only one argument of a command can take it."""
    if _stdin_taken:
        raise CommandError(f"{what} and {_stdin_taken[0]} cannot both be '-': standard input is read once", 2)
    _stdin_taken.append(what)
    data = sys.stdin.buffer.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise CommandError(f"{what} on standard input is over {max_bytes // 1_000_000} MB")
    if not data:
        raise CommandError(f"{what} is '-' but standard input is empty", 2)
    return data


FILE_ARGUMENTS = ("chart", "population", "source", "file")  # the dests that take a path or '-'


def check_one_stdin(args) -> None:
    """Before any reading: at most one file argument of a command may be '-'."""
    named = []
    for dest in FILE_ARGUMENTS:
        value = getattr(args, dest, None)
        values = value if isinstance(value, list) else [value]
        named += [f"--{'from' if dest == 'source' else dest}"] * sum(v == STDIN for v in values)
    if len(named) > 1:
        raise CommandError(f"{named[0]} and {named[1]} cannot both be '-': standard input is read once", 2)
