"""The simulated Fetch: a MuJoCo world, device emulators, and the *real* drivers talking to them.

::

    CanopenBase ──virtual CAN──▶ 2 × Cia402DriveEmulator ─┐
    SerialTorso ──────pty──────▶ TorsoControllerEmulator ──┼─ EmulatorHost tick ─▶ SimWorld.step
    SimCameraRig ◀───────────────── render ─────────────────┘

The robot software receives only :attr:`SimRobot.base`, :attr:`SimRobot.torso` and
:attr:`SimRobot.rig` (the hardware interfaces). :attr:`SimRobot.world` (true poses, segmentation)
is for evaluation code.
"""

from __future__ import annotations

import time
import uuid
from dataclasses import asdict

from hardware.canopen_base import CanopenBase
from hardware.config import RobotConfig
from hardware.interfaces import Base, Torso
from hardware.serial_torso import SerialTorso
from sim.camera_rig import DepthNoise, SimCameraRig
from sim.emulators.cia402 import wheel_drive_emulators
from sim.emulators.host import EmulatorHost
from sim.emulators.torso_controller import TorsoControllerEmulator
from sim.scene import Scene
from sim.world import SimWorld

EMULATOR_RATE_HZ = 200.0


class SimRobot:
    """Start with ``with SimRobot(scene, cfg) as robot:``; the drives are enabled and the torso homed
    on entry, and everything is stopped and closed on exit (also after an exception)."""

    def __init__(
        self,
        scene: Scene,
        cfg: RobotConfig,
        *,
        start: tuple[float, float, float] | None = None,
        downscale: int = 1,
        depth_noise: DepthNoise | None = None,
        seed: int = 0,
    ) -> None:
        self.cfg = cfg
        self.world = SimWorld(scene, cfg, start=start)
        self.channel = f"legs-sim-{uuid.uuid4().hex[:12]}"
        self.left_drive, self.right_drive = wheel_drive_emulators(cfg, self.channel)
        self.torso_controller = TorsoControllerEmulator(cfg, initial_height=self.world.torso_height())
        self.host = EmulatorHost(
            [self.left_drive, self.right_drive, self.torso_controller],
            rate_hz=EMULATOR_RATE_HZ,
            on_tick=self._tick,
            stall_s=cfg.hardware.torso.timeout_s,
        )
        self._base: CanopenBase | None = None
        self._torso: SerialTorso | None = None
        self._rig = SimCameraRig(
            self.world,
            cfg,
            downscale=downscale,
            depth_noise=depth_noise,
            seed=seed,
            clock=time.monotonic,
            torso_height=lambda: self.torso.height(),
        )

    def _tick(self, dt: float) -> None:
        wheels = (self.left_drive.wheel_velocity, self.right_drive.wheel_velocity)
        self.world.step(dt, wheels, self.torso_controller.height)

    def start(self) -> SimRobot:
        """Run the emulators, then bring the drivers up exactly as on the robot.

        Call from the thread that will capture frames: the first render creates the GL context (it
        is bound to this thread), and doing it before the drivers start keeps its ~0.5 s hold of the
        interpreter from starving the CAN heartbeats.
        """
        cam = self.cfg.cameras[0]
        self.world.render(cam.name, cam.width // self._rig.downscale, cam.height // self._rig.downscale)
        self.host.start()
        try:
            self._base = CanopenBase(self.cfg, can_interface="virtual", can_channel=self.channel)
            self._base.enable()
            self._torso = SerialTorso(self.cfg, port=self.torso_controller.port)
            self._torso.home()
        except BaseException:
            self.close()
            raise
        return self

    @property
    def base(self) -> Base:
        if self._base is None:
            raise RuntimeError("SimRobot is not started")
        return self._base

    @property
    def torso(self) -> Torso:
        if self._torso is None:
            raise RuntimeError("SimRobot is not started")
        return self._torso

    def device_diagnostics(self) -> dict:
        """Counters of the emulated devices and their links since start, for reports (a spurious
        HARDWARE_FAULT is told from a real one by them): the emulator host's tick stats, the torso
        driver's :class:`~hardware.serial_torso.LinkStats` and what the torso controller received."""
        host = self.host.stats
        out: dict = {
            "emulator_ticks": host.ticks,
            "emulator_late_ticks": host.late_ticks,
            "emulator_stalls": host.stalls,
            "emulator_max_tick_interval_ms": round(host.max_dt * 1000, 1),
            "torso_controller": {
                "frames_received": self.torso_controller.frames_received,
                "replies_sent": self.torso_controller.replies_sent,
                "bytes_dropped": self.torso_controller.bytes_dropped,
                "max_serve_gap_ms": round(self.torso_controller.max_serve_gap_s * 1000, 1),
            },
        }
        if self._torso is not None:
            link = self._torso.link_stats
            out["torso_link"] = {
                **{k: v for k, v in asdict(link).items() if not k.endswith("_s")},
                "max_rtt_ms": round(link.max_rtt_s * 1000, 1),
                "max_overrun_ms": round(link.max_overrun_s * 1000, 1),
            }
        return out

    @property
    def rig(self) -> SimCameraRig:
        """The camera rig (a :class:`CameraRig`; ``capture_with_truth`` is for evaluation only)."""
        return self._rig

    def close(self) -> None:
        """Stop the base and torso, then close drivers, emulators and the world."""
        errors: list[BaseException] = []
        for closer in (
            self._base.close if self._base else None,
            self._torso.close if self._torso else None,
            self.host.stop,
            self.left_drive.close,
            self.right_drive.close,
            self.torso_controller.close,
            self.world.close,
        ):
            if closer is None:
                continue
            try:
                closer()
            except Exception as e:  # keep closing the rest; report the first failure
                errors.append(e)
        self._base = self._torso = None
        if errors:
            raise errors[0]

    def __enter__(self) -> SimRobot:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
