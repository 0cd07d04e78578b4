"""The Bento Arm through brachIOplexus, over UDP, as the lab's Python tools drive it.

brachIOplexus (the BLINC lab's control program) owns the servo bus and
exchanges datagrams with clients on the same computer
(:mod:`app.arms.protocol_bento` has the packet layouts):

* a receiver thread takes state datagrams on ``bind_host:state_port``
  (127.0.0.1:30007), drops and counts bad ones, and keeps the latest position,
  speed, load and temperature of every servo with the time it arrived;
* :meth:`read` returns that state, or raises :class:`BackendError` when some
  servo has not been heard from within ``stale_timeout_s`` (0.2 s): stale data
  is a fault, not a reading; likewise for a temperature above the arm's
  ``max_temperature_c``;
* :meth:`send` turns joint velocities into goal positions and moving speeds
  (:class:`app.arms.mx.GoalSpeedCommander`: goal a short horizon ahead, speed
  never 0, goals inside the tick limits, stopped joints latched where they
  stopped) and sends one command datagram to ``host:command_port``
  (127.0.0.1:30006) with an entry for every joint.

``stats`` counts packets: received, valid, dropped by kind (``bad_short``,
``bad_header``, ``bad_length``, ``bad_checksum``, ``bad_id``), sent, and reads
refused as stale.
"""

from __future__ import annotations

import socket
import threading
import time
from collections import Counter
from typing import Any

import numpy as np

from app.arms.base import ArmBackend, ArmReading, BackendError, register_backend
from app.arms.config import ArmConfig
from app.arms.mx import MX_SPEED_UNIT_RAD_S, GoalSpeedCommander, ServoCommand, decode_directional
from app.arms.protocol_bento import PacketError, decode_state, encode_command
from app.core.clock import Clock, RealClock

__all__ = ["BrachIOplexusArm"]


class BrachIOplexusArm(ArmBackend):
    """A brachIOplexus UDP client (see module docstring)."""

    def __init__(
        self,
        config: ArmConfig,
        *,
        clock: Clock | None = None,
        host: str = "127.0.0.1",
        command_port: int = 30006,
        bind_host: str = "127.0.0.1",
        state_port: int = 30007,
        stale_timeout_s: float = 0.2,
        connect_timeout_s: float = 2.0,
        horizon_s: float = 0.15,
        stop_speed_units: int = 10,
    ) -> None:
        ids = [j.servo_id for j in config.joints]
        if ids != sorted(ids) or len(set(ids)) != len(ids):
            raise ValueError(f"brachIOplexus commands go in id order: joints must have increasing ids, got {ids}")
        self.config = config
        self.clock = clock if clock is not None else RealClock()
        self.host, self.command_port = str(host), int(command_port)
        self.bind_host, self.state_port = str(bind_host), int(state_port)
        self.stale_timeout_s = float(stale_timeout_s)
        self.connect_timeout_s = float(connect_timeout_s)
        self.commander = GoalSpeedCommander(config, horizon_s=horizon_s, stop_speed_units=stop_speed_units)
        self.ids = tuple(ids)
        self._index = {sid: i for i, sid in enumerate(ids)}
        n = config.n_joints
        self._lock = threading.Lock()
        self._raw = np.zeros((n, 5), dtype=np.int64)
        """Latest (position, velocity, load, temperature, state) per servo."""
        self._heard = np.full(n, -np.inf)
        """When each servo's latest state arrived (clock time)."""
        self._stats: Counter[str] = Counter()
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.last_command: ServoCommand | None = None

    # -- connection ---------------------------------------------------------------
    def connect(self) -> None:
        if self._sock is not None:
            return
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.bind_host, self.state_port))
        except OSError as e:
            sock.close()
            raise BackendError(
                f"brachIOplexus: cannot listen on {self.bind_host}:{self.state_port} ({e}); "
                "is another client running?") from None
        sock.settimeout(0.05)
        self.state_port = sock.getsockname()[1]
        self._sock = sock
        self._stop.clear()
        self._heard[:] = -np.inf
        self.commander.reset()
        self._thread = threading.Thread(target=self._receive, name="brachioplexus-rx", daemon=True)
        self._thread.start()
        # Wall time here, whatever the session's clock: this waits for the network.
        deadline = time.monotonic() + self.connect_timeout_s
        while not np.isfinite(self._heard).all():
            if time.monotonic() > deadline:
                missing = [sid for sid, t in zip(self.ids, self._heard, strict=True) if not np.isfinite(t)]
                self._close()
                raise BackendError(
                    f"brachIOplexus: no state for servo(s) {missing} on {self.bind_host}:{self.state_port} "
                    f"within {self.connect_timeout_s} s; is brachIOplexus running with UDP enabled?")
            time.sleep(0.005)
        self.hold()

    def disconnect(self) -> None:
        if self._sock is None:
            return
        try:
            self.hold()
        except BackendError:
            pass
        self._close()

    def _close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    @property
    def stats(self) -> dict[str, int]:
        """Packet counters (a copy)."""
        return dict(self._stats)

    # -- receiving ------------------------------------------------------------------
    def _receive(self) -> None:
        sock = self._sock
        assert sock is not None
        stats = self._stats
        while not self._stop.is_set():
            try:
                data = sock.recv(2048)
            except TimeoutError:
                continue
            except OSError:
                return
            stats["rx_packets"] += 1
            try:
                servos = decode_state(data, self._index)
            except PacketError as e:
                stats[f"bad_{e.kind}"] += 1
                continue
            now = self.clock.now()
            with self._lock:
                for s in servos:
                    i = self._index[s.servo_id]
                    self._raw[i] = (s.position, s.velocity, s.load, s.temperature, s.state)
                    self._heard[i] = now
            stats["rx_valid"] += 1

    def _latest(self, *, fresh: bool) -> tuple[np.ndarray, float]:
        """(raw state copy, time of its oldest servo entry); BackendError if stale and ``fresh``."""
        if self._sock is None:
            raise BackendError("brachIOplexus: not connected")
        with self._lock:
            raw = self._raw.copy()
            oldest = float(self._heard.min())
        if not np.isfinite(oldest):
            raise BackendError("brachIOplexus: no state received yet")
        if fresh:
            age = self.clock.now() - oldest
            if age > self.stale_timeout_s:
                self._stats["stale_reads"] += 1
                raise BackendError(f"brachIOplexus: state is {age:.3f} s old (limit {self.stale_timeout_s} s)")
        return raw, oldest

    # -- the interface ----------------------------------------------------------------
    def read(self) -> ArmReading:
        raw, t = self._latest(fresh=True)
        temp = raw[:, 3].astype(np.float64)
        hot = temp > self.config.max_temperature_c
        if hot.any():
            i = int(np.argmax(hot))
            raise BackendError(
                f"brachIOplexus: servo {self.ids[i]} at {temp[i]:.0f} C, above {self.config.max_temperature_c:.0f} C")
        cfg = self.config
        direction = np.array([j.direction for j in cfg.joints], dtype=np.float64)
        return ArmReading(
            angles_rad=cfg.ticks_to_rad(raw[:, 0]),
            velocity_rad_s=direction * decode_directional(raw[:, 1]) * MX_SPEED_UNIT_RAD_S,
            time_s=t,
            extra={"position_ticks": raw[:, 0], "load_percent": decode_directional(raw[:, 2]) * 0.1,
                   "temperature_c": temp, "state": raw[:, 4]},
        )

    def send(self, velocity_rad_s: np.ndarray) -> np.ndarray:
        raw, _ = self._latest(fresh=True)
        cmd = self.commander.command(velocity_rad_s, raw[:, 0])
        self._transmit(cmd)
        return cmd.velocity_rad_s

    def hold(self) -> np.ndarray:
        # Holding is what a fault asks for, so it uses the last state even if stale.
        raw, _ = self._latest(fresh=False)
        cmd = self.commander.hold(raw[:, 0])
        self._transmit(cmd)
        return cmd.velocity_rad_s

    def _transmit(self, cmd: ServoCommand) -> None:
        packet = encode_command(cmd.goal_ticks.tolist(), cmd.speed_units.tolist())
        sock = self._sock
        if sock is None:
            raise BackendError("brachIOplexus: not connected")
        try:
            sock.sendto(packet, (self.host, self.command_port))
        except OSError as e:
            self._stats["tx_errors"] += 1
            raise BackendError(f"brachIOplexus: send to {self.host}:{self.command_port} failed: {e}") from None
        self._stats["tx_packets"] += 1
        self.last_command = cmd


@register_backend("brachioplexus")
def _make_brachioplexus(config: ArmConfig, **options: Any) -> BrachIOplexusArm:
    return BrachIOplexusArm(config, **options)
