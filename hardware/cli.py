"""``legs hw ...``: hardware self-test against the emulators or real hardware.

``legs hw selftest --sim [--json]`` runs the drivers against the emulated drives and torso controller;
``legs hw selftest --can-interface socketcan --can-channel can0 --serial /dev/ttyUSB0`` runs the same
checks (without fault injection) on the robot. Exit codes: 0 all checks passed, 1 a check failed or a
device could not be opened, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import logging
import sys

import can

from hardware.config import DEFAULT_ROBOT_YAML, load_robot_config
from hardware.selftest import Check, run_selftest
from skills.cli import UsageError, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("hw", help="hardware drivers: self-test")
    hsub = p.add_subparsers(dest="cmd", metavar="CMD", required=True)
    st = hsub.add_parser(
        "selftest",
        help="enable, drive a square, move the torso, inject faults (--sim); report measured figures",
        description="Self-test of the base and torso drivers. WARNING: without --sim the robot drives a "
        "square (default 0.5 m side) and moves its torso through its range: clear the area.",
    )
    st.add_argument("--sim", action="store_true", help="run against the emulators (adds the fault checks)")
    st.add_argument("--json", action="store_true", help='print {"checks": [...]} as JSON on stdout')
    st.add_argument("--can-interface", help="python-can interface (default robot.yaml hardware.base)")
    st.add_argument("--can-channel", help="CAN channel, e.g. can0 (default robot.yaml hardware.base)")
    st.add_argument("--serial", help="torso controller port (default robot.yaml hardware.torso.port)")
    st.add_argument("--square-side", type=float, default=0.5, help="side of the driven square in m")
    st.add_argument("--no-torso", action="store_true", help="skip the torso checks")
    st.add_argument("--robot-yaml", default=str(DEFAULT_ROBOT_YAML), help="robot description to use")
    st.add_argument("--verbose", action="store_true", help="log driver warnings (faults) on stderr")
    st.set_defaults(func=run_selftest_cmd)


def run_selftest_cmd(args: argparse.Namespace) -> int:
    if args.sim and (args.can_interface or args.can_channel or args.serial):
        raise UsageError(
            "--sim runs against the emulators; it takes no --can-interface, --can-channel or --serial"
        )
    if args.can_interface is not None and args.can_interface not in can.VALID_INTERFACES:
        raise UsageError(
            f"unknown --can-interface {args.can_interface!r}; python-can knows {sorted(can.VALID_INTERFACES)}"
        )
    if not args.square_side > 0:
        raise UsageError(f"--square-side must be positive, got {args.square_side}")
    cfg = load_robot_config(args.robot_yaml)
    logging.basicConfig(
        level=logging.WARNING if args.verbose else logging.ERROR, format="%(levelname)s %(name)s: %(message)s"
    )

    def progress(check: Check) -> None:
        line = f"{'PASS' if check.passed else 'FAIL'} {check.name}: {check.detail}"
        print(line, file=sys.stderr if args.json else sys.stdout, flush=True)

    checks = run_selftest(
        cfg,
        sim=args.sim,
        can_interface=args.can_interface,
        can_channel=args.can_channel,
        serial_port=args.serial,
        square_side=args.square_side,
        with_torso=not args.no_torso,
        progress=progress,
    )
    passed = bool(checks) and all(c.passed for c in checks)
    if args.json:
        print_json(
            {
                "mode": "sim" if args.sim else "hardware",
                "passed": passed,
                "checks": [c.as_dict() for c in checks],
            }
        )
    else:
        print(f"{sum(c.passed for c in checks)}/{len(checks)} checks passed")
    return 0 if passed else 1
