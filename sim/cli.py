"""``legs sim ...``: scenes, rendering, recording, and the demo (evaluation-side tooling)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="the simulated robot and rooms")
    p.add_subparsers(dest="cmd", metavar="CMD", required=True)
