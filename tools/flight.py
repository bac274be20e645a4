"""A stack with a ground station of its own, driven on simulation time: tools.stack.Stack + tools.gcs_client.GcsClient.

Every flight uses its own free sim-link and GCS ports and a log folder of its
own, so flights (and tests) can run side by side. Waits are on simulation
time (the last row of the plant's truth log), each with a hard wall-clock
limit; the stack is stopped (and killed if need be) on leaving the ``with``
block, whatever happened inside it. The robustness matrix
(tools.robustness) and the end-to-end tests fly through it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from sitl.truth_log import read_truth_log
from tools.gcs_client import GcsClient
from tools.stack import BusChoice, Stack, StackConfig, StackError, free_udp_port, last_truth_time_s
from uuv_autopilot.gnc.attitude import error_angle, error_quaternion


def attitude_errors_deg(q_target: Sequence[float], qs: np.ndarray) -> np.ndarray:
    return np.array([math.degrees(error_angle(error_quaternion(tuple(q_target), tuple(q)))) for q in qs])


def arm_guided(gcs: GcsClient) -> None:
    """GUIDED, then armed, seen in the vehicle's heartbeat; StackError saying which step failed."""
    ack = gcs.set_mode("GUIDED")
    if not ack.accepted:
        raise StackError(f"GUIDED refused: {ack}")
    ack = gcs.arm()
    if not ack.accepted:
        raise StackError(f"arm refused: {ack.reason}")
    if gcs.wait_state(lambda hb: hb.armed and hb.mode_name == "GUIDED", 5.0) is None:
        raise StackError("the vehicle did not report armed in GUIDED within 5 s")


class Flight:
    """A started stack and a ground station (tools.gcs_client.GcsClient) on a GCS link of its own."""

    def __init__(self, tmp_path: Path, *, vehicle: str = "bluerov2_heavy", clock: str = "lockstep",
                 rate_hz: float = 100.0, plant_args: Sequence[str] = (), autopilot_args: Sequence[str] = (),
                 params: Sequence[tuple[str, float]] = (), record_can: bool = False,
                 bus: BusChoice | None = None, health_timeout_s: float = 60.0, state: str | None = None,
                 seed: int = 0, max_speed: float | None = None) -> None:
        self.gcs_port = free_udp_port()
        self.config = StackConfig(
            log_dir=Path(tmp_path) / "run", vehicle=vehicle, clock=clock, rate_hz=rate_hz,
            bus=bus or BusChoice.parse("udp_multicast"), gcs_links=(f"udpout:127.0.0.1:{self.gcs_port}",),
            plant_args=tuple(plant_args), autopilot_args=tuple(autopilot_args), params=tuple(params),
            record_can=record_can, state=state, seed=seed, max_speed=max_speed,
        )
        self.stack = Stack(self.config)
        self.gcs: GcsClient | None = None
        self.health_timeout_s = health_timeout_s

    def __enter__(self) -> Flight:
        try:
            self.gcs = GcsClient(f"udpin:127.0.0.1:{self.gcs_port}")
            self.stack.start()
            self.stack.wait_healthy(self.health_timeout_s)
            self.gcs.wait_heartbeat(10.0)
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        try:
            if self.gcs is not None:
                self.gcs.close()
        finally:
            self.stack.stop()

    # -- time

    def sim_time(self) -> float:
        t = last_truth_time_s(self.stack.truth_log_path())
        return 0.0 if t is None else t

    def pump(self, seconds: float = 0.05) -> None:
        """Serve both links (the ground station's heartbeat goes out) for a moment."""
        self.gcs.poll(seconds)
        self.stack.poll_monitor(0.0)

    def run_until(self, t_sim_s: float, *, wall_timeout_s: float = 120.0,
                  each: Callable[[], None] | None = None, killed: Sequence[str] = ()) -> float:
        """Serve the links until the plant's simulation time reaches t_sim_s.

        StackError if a child dies, except those named in killed (a fault the test caused).
        """
        deadline = time.monotonic() + wall_timeout_s
        while True:
            now = self.sim_time()
            if now >= t_sim_s:
                return now
            for child in self.stack.children():
                if child.poll() is not None and child.name not in killed:
                    raise StackError(f"while waiting for t = {t_sim_s:g} s: {child.exit().describe()}")
            if time.monotonic() > deadline:
                raise StackError(f"simulation time {now:.2f} s did not reach {t_sim_s:g} s within "
                                 f"{wall_timeout_s:g} s wall")
            if each is not None:
                each()
            self.pump(0.05)

    def run_for(self, sim_s: float, **kwargs) -> float:
        return self.run_until(self.sim_time() + sim_s, **kwargs)

    # -- commands

    def arm_guided(self) -> None:
        if self.gcs is None:
            raise StackError("the flight has no ground station yet: start it first")
        arm_guided(self.gcs)

    def send_position(self, position_ned_m: Sequence[float], yaw_rad: float = 0.0, repeats: int = 3) -> float:
        """Send a position target a few times (UDP); the simulation time just before the first."""
        t = self.sim_time()
        for _ in range(repeats):
            self.gcs.send_position_target(tuple(position_ned_m), yaw_rad=yaw_rad)
            self.pump(0.02)
        return t

    def send_attitude(self, q: Sequence[float], repeats: int = 3) -> float:
        t = self.sim_time()
        for _ in range(repeats):
            self.gcs.send_attitude_target(tuple(q))
            self.pump(0.02)
        return t

    def texts(self) -> list[str]:
        return [s.text for s in self.gcs.take_statustexts()]

    # -- logs

    def truth(self, start: int | None = None):
        return read_truth_log(self.stack.truth_log_path(start))
