"""``legs hw ...``: hardware self-test against the emulators or real hardware."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("hw", help="hardware drivers: self-test")
    p.add_subparsers(dest="cmd", metavar="CMD", required=True)
