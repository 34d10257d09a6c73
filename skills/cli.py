"""The ``legs`` command line.

Command groups are plugins registered under the ``legs.commands`` entry-point group (pyproject.toml):
each exposes ``register(subparsers)`` and sets ``func(args) -> int`` on its parsers. This keeps the
robot software free of simulator imports (``sim`` registers its own group) while one command serves
both. Exit codes: 0 ok, 1 the job failed, 2 bad input (invalid config, unknown name), 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from importlib.metadata import entry_points
from typing import Any

from hardware.config import ConfigError

# Spinning OpenMP workers (the default) cost ~9x per training step on a shared 2-core CPU; set before any
# plugin imports torch.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class UsageError(Exception):
    """Bad command-line input; the message says what is wrong and what is valid."""


def print_json(obj: Any) -> None:
    """Print ``obj`` as JSON on stdout (numpy scalars and arrays become plain numbers and lists)."""

    def default(o: Any) -> Any:
        if hasattr(o, "tolist"):
            return o.tolist()
        raise TypeError(f"not JSON serialisable: {type(o).__name__}")

    json.dump(obj, sys.stdout, indent=2, default=default)
    sys.stdout.write("\n")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="legs", description="LEGS find-object skill for a Fetch-class robot"
    )
    sub = parser.add_subparsers(dest="group", metavar="COMMAND", required=True)
    for ep in sorted(entry_points(group="legs.commands"), key=lambda e: e.name):
        try:
            register = ep.load()
        except Exception as e:  # one broken plugin (e.g. a missing optional dependency) keeps the rest usable
            print(
                f"legs: warning: command group {ep.name!r} unavailable: {type(e).__name__}: {e}",
                file=sys.stderr,
            )
            continue
        register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ConfigError, UsageError) as e:
        print(f"legs: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyError as e:  # unknown scene / camera / object: the message lists the valid names
        print(f"legs: error: {e.args[0] if e.args else e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("legs: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
