"""Helpers shared by subcommands: JSON output and clear failures."""

from __future__ import annotations

import json
import sys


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

