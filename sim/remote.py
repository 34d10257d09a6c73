"""The simulated robot in its own process, as a real robot's drives run on their own hardware.

In one process, the map trainer's Python and torch threads compete with the emulated drives' CAN
heartbeats and the physics tick for the interpreter and the two cores; a late heartbeat is then a
(spurious) hardware fault. :class:`RemoteSimSession` runs :class:`sim.provider.SimSession` (physics,
emulators, the real CANopen/serial drivers, rendering) in a child process and hands the robot
software proxies of the same :class:`~hardware.interfaces.Base` / :class:`~hardware.interfaces.Torso`
/ :class:`~hardware.interfaces.CameraRig` interfaces. Calls cross two pipes: one for captures (served
on the child's GL thread) and one for everything else, so a 50 ms render never delays a base command.
Exceptions (e.g. :class:`hardware.errors.HardwareFault`) are re-raised in the caller.
"""

from __future__ import annotations

import gc
import multiprocessing as mp
import os
import threading
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from hardware.config import RobotConfig
from hardware.interfaces import Base, CameraRig, DeviceStatus, Odometry, RigFrames, Torso
from sim.scene import Scene, load_scene

START_TIMEOUT_S = 120.0
PARENT_POLL_S = 1.0
DRIVER_NICE = -10  # the robot process outranks the robot software's training threads


def outrank_robot_software() -> None:
    """Nice this thread (and the threads it starts) to ``DRIVER_NICE``: the drives' real-time threads
    first, as on a robot's RT kernel. Needs privileges; without them nothing changes."""
    try:
        os.setpriority(os.PRIO_PROCESS, 0, DRIVER_NICE)
    except OSError:
        pass


class RemoteError(RuntimeError):
    """The robot process died or stopped answering."""


class _Channel:
    """One pipe end shared by threads: a call is a locked send + receive."""

    def __init__(self, conn: Connection) -> None:
        self.conn = conn
        self.lock = threading.Lock()

    def call(self, target: str, method: str, *args: Any) -> Any:
        with self.lock:
            try:
                self.conn.send((target, method, args))
                ok, value = self.conn.recv()
            except (EOFError, OSError, BrokenPipeError) as e:
                raise RemoteError(f"the simulated robot process is gone ({type(e).__name__})") from e
        if not ok:
            raise value
        return value


class _RemoteBase(Base):
    def __init__(self, ch: _Channel) -> None:
        self._ch = ch

    def enable(self) -> None:
        self._ch.call("base", "enable")

    def command(self, v: float, omega: float) -> None:
        self._ch.call("base", "command", float(v), float(omega))

    def stop(self) -> None:
        self._ch.call("base", "stop")

    def odometry(self) -> Odometry:
        return self._ch.call("base", "odometry")

    def status(self) -> DeviceStatus:
        return self._ch.call("base", "status")

    def estop(self) -> None:
        self._ch.call("base", "estop")

    def reset_estop(self) -> None:
        self._ch.call("base", "reset_estop")

    def reset(self) -> None:
        self._ch.call("base", "reset")


class _RemoteTorso(Torso):
    def __init__(self, ch: _Channel) -> None:
        self._ch = ch

    def home(self) -> None:
        self._ch.call("torso", "home")

    def move_to(self, height: float) -> None:
        self._ch.call("torso", "move_to", float(height))

    def height(self) -> float:
        return self._ch.call("torso", "height")

    def stop(self) -> None:
        self._ch.call("torso", "stop")

    def status(self) -> DeviceStatus:
        return self._ch.call("torso", "status")

    def reset(self) -> None:
        self._ch.call("torso", "reset")


class _RemoteRig(CameraRig):
    def __init__(self, ch: _Channel, names: list[str]) -> None:
        self._ch = ch
        self._names = names

    @property
    def camera_names(self) -> list[str]:
        return list(self._names)

    def capture(self) -> RigFrames:
        return self._ch.call("rig", "capture")


class RemoteSimSession:
    """Same surface as :class:`sim.provider.SimSession`, with the robot in a child process."""

    def __init__(self, cfg: RobotConfig, scene: str | Scene, **options: Any) -> None:
        self.scene = scene if isinstance(scene, Scene) else load_scene(scene)
        self.name = f"sim:{self.scene.name}"
        self._args = (cfg, self.scene, options)
        self._proc: mp.process.BaseProcess | None = None
        self._rig_ch: _Channel | None = None
        self._ctl: _Channel | None = None
        self.base: Base
        self.torso: Torso
        self.rig: CameraRig

    def start(self) -> RemoteSimSession:
        ctx = mp.get_context("spawn")  # a fresh interpreter: no inherited threads, locks or GL state
        rig_parent, rig_child = ctx.Pipe()
        ctl_parent, ctl_child = ctx.Pipe()
        self._proc = ctx.Process(
            target=_serve,
            args=(*self._args, rig_child, ctl_child, os.getpid()),
            name="sim-robot",
            daemon=True,
        )
        self._proc.start()
        rig_child.close()
        ctl_child.close()
        if not ctl_parent.poll(START_TIMEOUT_S):
            self._kill()
            raise RemoteError(f"the simulated robot did not start within {START_TIMEOUT_S:.0f} s")
        ok, value = ctl_parent.recv()
        if not ok:
            self._kill()
            raise value
        self._rig_ch, self._ctl = _Channel(rig_parent), _Channel(ctl_parent)
        self.base, self.torso = _RemoteBase(self._ctl), _RemoteTorso(self._ctl)
        self.rig = _RemoteRig(self._rig_ch, value)
        return self

    def close(self) -> None:
        """Stop and close the robot (drivers stop the base and torso), then end the process."""
        error: BaseException | None = None
        if self._ctl is not None and self._proc is not None and self._proc.is_alive():
            try:
                self._ctl.call("session", "close")
            except BaseException as e:  # still end the process; report after
                error = e
        self._kill()
        if error is not None and not isinstance(error, RemoteError):
            raise error

    def _kill(self) -> None:
        if self._proc is not None:
            self._proc.join(timeout=10.0)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join()
            self._proc = None

    def __enter__(self) -> RemoteSimSession:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- evaluation hooks, forwarded ----------------------------------------------------------
    def true_pose(self) -> tuple[float, float, float]:
        return self._call("true_pose")

    def true_trajectory(self) -> np.ndarray:
        return self._call("true_trajectory")

    def evaluate_goal(
        self,
        query: str,
        object_point: np.ndarray | None = None,
        final_pose: tuple[float, float, float] | None = None,
    ) -> dict:
        return self._call("evaluate_goal", query, object_point, final_pose)

    def map_to_world(self, xyz: np.ndarray) -> np.ndarray:
        return self._call("map_to_world", xyz)

    def world_to_map(self, xyz: np.ndarray) -> np.ndarray:
        return self._call("world_to_map", xyz)

    def inject_fault(self, device: str, fault: str) -> None:
        self._call("inject_fault", device, fault)

    def device_diagnostics(self) -> dict:
        return self._call("device_diagnostics")

    def base_contacts(self) -> dict[str, float]:
        return self._call("base_contacts")

    def _call(self, method: str, *args: Any) -> Any:
        if self._ctl is None:
            raise RemoteError("the simulated robot is not started")
        return self._ctl.call("session", method, *args)


def _serve(
    cfg: RobotConfig, scene: Scene, options: dict, rig: Connection, ctl: Connection, parent_pid: int
) -> None:
    """Child process: start the session on this (GL) thread, serve control calls on a second thread
    and captures here, until the parent says close or goes away."""
    from sim.provider import SimSession

    outrank_robot_software()
    try:
        session = SimSession(cfg, scene, **options).start()
    except BaseException as e:
        ctl.send((False, e))
        return
    # The start-up heap (torch and the rest of the parent's main module, which spawn imports here too,
    # MuJoCo, canopen, the emulators) stays out of the cyclic collector: a full collection scanning
    # it stopped every thread of this process, and the drives' control loop missed cycles by 136-182
    # ms (18-24 ms frozen; benchmarks/bench_sim_loop.py), near the drives' 220 ms RPDO deadline: 3 of
    # 4 evaluation runs of session 17 ended on a spurious heartbeat or RPDO-deadline fault.
    gc.freeze()
    ctl.send((True, list(session.rig.camera_names)))
    done = threading.Event()
    targets = {"session": session, "base": session.base, "torso": session.torso, "rig": session.rig}

    def answer(conn: Connection, target: str, method: str, args: tuple) -> None:
        try:
            value = getattr(targets[target], method)(*args)
            conn.send((True, value))
        except BaseException as e:  # the caller re-raises it
            conn.send((False, e))

    def control() -> None:
        try:
            while not done.is_set():
                if not ctl.poll(PARENT_POLL_S):
                    if os.getppid() != parent_pid:
                        break  # orphaned: stop the robot
                    continue
                target, method, args = ctl.recv()
                if (target, method) == ("session", "close"):
                    break
                answer(ctl, target, method, args)
        except (EOFError, OSError):
            pass
        finally:
            done.set()

    thread = threading.Thread(target=control, name="sim-control", daemon=True)
    thread.start()
    try:
        while not done.is_set():
            if rig.poll(0.1):
                try:
                    target, method, args = rig.recv()
                except (EOFError, OSError):
                    break
                answer(rig, target, method, args)
    finally:
        done.set()
        try:
            session.close()
            ctl.send((True, None))
        except BaseException as e:
            try:
                ctl.send((False, e))
            except (OSError, BrokenPipeError):
                pass
