"""Differential-drive kinematics and encoder odometry (hardware/diff_drive.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hardware.diff_drive import DiffDriveKinematics, WheelEncoder, WheelOdometry, int32_delta, wrap_angle

R, TRACK, CPR = 0.0605, 0.37476, 16384


@pytest.fixture
def kin() -> DiffDriveKinematics:
    return DiffDriveKinematics(R, TRACK)


def test_from_config_uses_robot_yaml(robot_cfg):
    k = DiffDriveKinematics.from_config(robot_cfg)
    assert (k.wheel_radius, k.track_width) == (robot_cfg.base.wheel_radius_m, robot_cfg.base.track_width_m)


def test_rejects_non_positive_geometry():
    with pytest.raises(ValueError, match="wheel_radius"):
        DiffDriveKinematics(0.0, TRACK)


def test_straight_and_turn_in_place(kin):
    left, right = kin.wheel_rates(1.0, 0.0)
    assert left == pytest.approx(1.0 / R) and right == pytest.approx(1.0 / R)
    left, right = kin.wheel_rates(0.0, 2.0)  # CCW: the right wheel rolls forward
    assert right == pytest.approx(2.0 * TRACK / 2 / R) and left == pytest.approx(-right)


def test_wheel_rates_and_body_velocity_invert(kin):
    rng = np.random.default_rng(0)
    for v, w in rng.uniform(-3, 3, size=(50, 2)):
        assert kin.body_velocity(*kin.wheel_rates(v, w)) == pytest.approx((v, w), abs=1e-12)


def test_encoder_conversions():
    enc = WheelEncoder(CPR)
    assert enc.counts_to_rad(CPR) == pytest.approx(2 * math.pi)
    assert enc.rad_to_counts(math.pi) == pytest.approx(CPR / 2)


@pytest.mark.parametrize(
    ("new", "old", "delta"),
    [(10, 3, 7), (3, 10, -7), (-(2**31), 2**31 - 1, 1), (2**31 - 1, -(2**31), -1), (5, -5, 10)],
)
def test_int32_delta_wraps(new, old, delta):
    assert int32_delta(new, old) == delta


def test_wrap_angle():
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert -math.pi <= wrap_angle(math.pi) < math.pi


def _drive(
    odom: WheelOdometry,
    kin: DiffDriveKinematics,
    v: float,
    w: float,
    t: float,
    steps: int,
    start: tuple[float, float] = (0.0, 0.0),
) -> None:
    """Feed counts of a constant (v, w) for t seconds in ``steps`` readings (counts rounded)."""
    enc = odom.encoder
    wl, wr = kin.wheel_rates(v, w)
    for i in range(steps + 1):
        s = t * i / steps
        left = int(round(start[0] + enc.rad_to_counts(wl * s)))
        right = int(round(start[1] + enc.rad_to_counts(wr * s)))
        odom.update(((left + 2**31) % 2**32) - 2**31, ((right + 2**31) % 2**32) - 2**31)


def test_odometry_integrates_an_arc_exactly_even_with_coarse_steps(kin):
    v, w, t = 0.5, 0.8, 3.0
    exact_x, exact_y = v / w * math.sin(w * t), v / w * (1 - math.cos(w * t))
    for steps in (3, 300):
        odom = WheelOdometry(kin, WheelEncoder(CPR))
        _drive(odom, kin, v, w, t, steps)
        assert odom.x == pytest.approx(exact_x, abs=1e-4)
        assert odom.y == pytest.approx(exact_y, abs=1e-4)
        assert odom.yaw == pytest.approx(wrap_angle(w * t), abs=1e-4)


def test_odometry_straight_line_and_counter_wrap(kin):
    odom = WheelOdometry(kin, WheelEncoder(CPR))
    near_wrap = 2**31 - 5000.0  # both counters wrap during the motion
    _drive(odom, kin, 1.0, 0.0, 2.0, 100, start=(near_wrap, near_wrap))
    assert (odom.x, odom.y, odom.yaw) == pytest.approx((2.0, 0.0, 0.0), abs=1e-4)
    assert odom.distance == pytest.approx(2.0, abs=1e-4)


def test_first_reading_only_anchors_and_reanchor_keeps_pose(kin):
    odom = WheelOdometry(kin, WheelEncoder(CPR))
    odom.update(123456, -98765)
    assert (odom.x, odom.y, odom.yaw) == (0.0, 0.0, 0.0)
    odom.update(123456 + CPR, -98765 + CPR)  # one wheel turn forward on both sides
    x = odom.x
    assert x == pytest.approx(2 * math.pi * R)
    odom.reanchor()
    odom.update(0, 0)  # a re-initialised drive restarts its counter: no jump
    assert odom.x == x
    odom.reset(1.0, 2.0, 0.5)
    assert (odom.x, odom.y, odom.yaw) == (1.0, 2.0, 0.5)
