"""The Bento Arm's Dynamixel MX servos driven directly: protocol 1.0 over a serial port.

For a USB2Dynamixel/U2D2 (or any half-duplex TTL/RS-485 adapter) at 1 Mbps,
without brachIOplexus. :mod:`app.arms.protocol_dynamixel` has the packets;
pyserial carries them (imported when the port is opened, so the backend is
listed without it and fails with a clear message when selected).

* :meth:`connect` pings every servo (each ping and write is tried twice), reads where each is, sets goal = present
  position with a slow moving speed (so nothing jumps when torque comes on)
  and switches torque on, checking each servo's answer.
* :meth:`read` reads present position, speed, load, voltage and temperature
  (addresses 36-43) of all servos with one BULK_READ (``read_mode="bulk"``, as
  the lab's software does) or one READ_DATA per servo (``"per_servo"``). A
  servo whose answer is missing or garbled is asked once more on its own; still
  nothing is a :class:`BackendError`.
* :meth:`send` maps velocities to goal position + moving speed
  (:class:`app.arms.mx.GoalSpeedCommander`: speed never 0, goals inside the
  tick limits) and writes them to all servos with one SYNC_WRITE at 30.
* A hardware error bit in any answer (overload, overheating, input voltage) or
  a temperature above the arm's ``max_temperature_c`` switches torque off on
  every servo and latches: reads and sends raise until :meth:`disconnect` and
  :meth:`connect` again (the servo firmware itself needs a reboot or power
  cycle to clear such an error). Other error bits (checksum, range,
  instruction, angle limit) mean a bad packet: that call raises, torque stays.
* ``timeout_s`` bounds one transaction. A USB serial adapter delivers bytes
  in batches of its latency timer (16 ms by default on FTDI chips such as the
  USB2Dynamixel's): the 40 ms default covers that; set the timer to 1 ms
  (docs/hardware.md) and a bulk read of five servos takes about 1 ms.
* :meth:`disconnect` holds, switches torque off and closes the port. Without
  torque an arm falls under gravity: support it first.

``stats`` counts packets sent, frames received, time-outs, bad checksums,
wrong ids or lengths, skipped bytes, retries and status errors.
"""

from __future__ import annotations

import time
from collections import Counter
from typing import Any, Literal

import numpy as np

from app.arms.base import ArmBackend, ArmReading, BackendError, register_backend
from app.arms.config import ArmConfig
from app.arms.mx import MX_SPEED_UNIT_RAD_S, GoalSpeedCommander, ServoCommand, decode_directional
from app.arms.protocol_dynamixel import (
    HARDWARE_ERRORS, PING, READ, WRITE, FrameParser, bulk_read_packet, error_names,
    instruction_packet, sync_write_packet,
)
from app.core.clock import Clock, RealClock

__all__ = ["DynamixelArm", "MX_ADDR"]

MX_ADDR = {"torque_enable": 24, "goal_position": 30, "moving_speed": 32, "present_position": 36,
           "present_speed": 38, "present_load": 40, "present_voltage": 42, "present_temperature": 43}
"""The MX control-table addresses this backend uses (protocol 1.0)."""
_STATE_ADDR, _STATE_LEN = 36, 8
"""One read covers present position, speed, load, voltage and temperature."""


class DynamixelArm(ArmBackend):
    """MX servos on a protocol 1.0 bus (see module docstring)."""

    def __init__(
        self,
        config: ArmConfig,
        *,
        clock: Clock | None = None,
        port: str = "/dev/ttyUSB0",
        baudrate: int = 1_000_000,
        timeout_s: float = 0.04,
        read_mode: Literal["bulk", "per_servo"] = "bulk",
        stale_timeout_s: float = 0.2,
        horizon_s: float = 0.15,
        stop_speed_units: int = 10,
    ) -> None:
        if read_mode not in ("bulk", "per_servo"):
            raise ValueError(f"read_mode must be 'bulk' or 'per_servo', got {read_mode!r}")
        self.config = config
        self.clock = clock if clock is not None else RealClock()
        self.port, self.baudrate = str(port), int(baudrate)
        self.timeout_s = float(timeout_s)
        self.read_mode = read_mode
        self.stale_timeout_s = float(stale_timeout_s)
        self.commander = GoalSpeedCommander(config, horizon_s=horizon_s, stop_speed_units=stop_speed_units)
        self.ids = tuple(j.servo_id for j in config.joints)
        self._direction = np.array([j.direction for j in config.joints], dtype=np.float64)
        self._ser: Any = None
        self._parser = FrameParser()
        self._stats: Counter[str] = Counter()
        self._present: np.ndarray | None = None
        self._t_read = -np.inf
        self.fault: str | None = None
        """A latched hardware fault (torque is off) until the next connect."""
        self.last_command: ServoCommand | None = None

    # -- connection -------------------------------------------------------------------
    def connect(self) -> None:
        if self._ser is not None:
            return
        try:
            import serial  # pyserial
        except ImportError:
            raise BackendError("dynamixel backend needs pyserial: pip install pyserial") from None
        try:
            # A write only queues a few bytes; its time-out is for a hung adapter, so it is
            # generous (a busy 2-core machine can stall a thread past a bus time-out).
            self._ser = serial.Serial(self.port, self.baudrate, timeout=self.timeout_s, write_timeout=0.2)
        except (serial.SerialException, OSError, ValueError) as e:
            raise BackendError(f"dynamixel: cannot open {self.port}: {e}") from None
        try:
            missing = [i for i in self.ids if not self._ping(i)]
            if missing:
                raise BackendError(f"dynamixel: no answer from servo id(s) {missing} on {self.port} "
                                   f"at {self.baudrate} baud")
            self.fault = None
            self.commander.reset()
            self._present = self._read_state()[:, 0].astype(np.float64)
            self._t_read = self.clock.now()
            self._transmit(self.commander.hold(self._present))
            for i in self.ids:
                self._write(i, MX_ADDR["torque_enable"], b"\x01")
        except BackendError:
            try:  # servos enabled before the failure must not stay stiff on a dead session
                self._torque_off()
            except BackendError:
                pass
            self._close()
            raise

    def disconnect(self) -> None:
        if self._ser is None:
            return
        try:
            if self.fault is None:
                self.hold()
            self._torque_off()
        except BackendError:
            pass
        self._close()

    def _close(self) -> None:
        if self._ser is not None:
            try:
                self._ser.close()
            except Exception:
                pass
            self._ser = None

    @property
    def stats(self) -> dict[str, int]:
        return {**self._stats, "skipped_bytes": self._parser.skipped_bytes}

    # -- bus transactions ---------------------------------------------------------------
    def _tx(self, packet: bytes) -> None:
        if self._ser is None:
            raise BackendError("dynamixel: not connected")
        try:
            self._ser.write(packet)
        except Exception as e:  # serial.SerialException, OSError
            raise BackendError(f"dynamixel: write to {self.port} failed: {e}") from None
        self._stats["tx_packets"] += 1

    def _transact(self, packet: bytes, expect: dict[int, int]) -> dict[int, tuple[int, bytes]]:
        """Send ``packet``; collect the status of each id in ``expect`` (id -> param count).

        Returns ``{id: (error bits, params)}`` for the answers that arrived intact.
        """
        ser = self._ser
        if ser is None:
            raise BackendError("dynamixel: not connected")
        try:
            ser.reset_input_buffer()
        except Exception as e:
            raise BackendError(f"dynamixel: {self.port}: {e}") from None
        self._parser.clear()
        self._tx(packet)
        got: dict[int, tuple[int, bytes]] = {}
        deadline = time.monotonic() + self.timeout_s
        need = sum(6 + n for n in expect.values())
        while len(got) < len(expect):
            try:
                data = ser.read(max(1, need))
            except Exception as e:
                raise BackendError(f"dynamixel: read from {self.port} failed: {e}") from None
            if not data:
                self._stats["timeouts"] += 1
                break
            for f in self._parser.feed(data):
                self._stats["rx_frames"] += 1
                if not f.checksum_ok:
                    self._stats["bad_checksum"] += 1
                elif f.dxl_id not in expect or f.dxl_id in got:
                    self._stats["wrong_id"] += 1
                elif len(f.params) != expect[f.dxl_id]:
                    self._stats["bad_length"] += 1
                else:
                    got[f.dxl_id] = (f.code, f.params)
            need = sum(6 + n for i, n in expect.items() if i not in got) - self._parser.pending
            if time.monotonic() > deadline:
                if len(got) < len(expect):
                    self._stats["timeouts"] += 1
                break
        return got

    def _ask(self, packet: bytes, dxl_id: int, n_params: int, tries: int = 2) -> dict[int, tuple[int, bytes]]:
        """A unicast transaction, repeated once if the answer is lost or garbled."""
        for attempt in range(tries):
            got = self._transact(packet, {dxl_id: n_params})
            if got:
                return got
            if attempt + 1 < tries:
                self._stats["retries"] += 1
        return {}

    def _ping(self, dxl_id: int) -> bool:
        return dxl_id in self._ask(instruction_packet(dxl_id, PING), dxl_id, 0)

    def _write(self, dxl_id: int, address: int, data: bytes) -> None:
        got = self._ask(instruction_packet(dxl_id, WRITE, bytes((address,)) + data), dxl_id, 0)
        if dxl_id not in got:
            raise BackendError(f"dynamixel: no answer from servo {dxl_id} to a write at {address}")
        self._check_errors({dxl_id: got[dxl_id][0]})

    def _read_state(self) -> np.ndarray:
        """(position, speed, load, voltage, temperature) raw, one row per servo, id order."""
        expect = {i: _STATE_LEN for i in self.ids}
        got: dict[int, tuple[int, bytes]] = {}
        if self.read_mode == "bulk":
            got = self._transact(bulk_read_packet((i, _STATE_ADDR, _STATE_LEN) for i in self.ids), expect)
        else:
            for i in self.ids:
                got.update(self._read_one(i))
        for i in self.ids:
            if i not in got:  # one more try, on its own
                self._stats["retries"] += 1
                got.update(self._read_one(i))
        missing = [i for i in self.ids if i not in got]
        if missing:
            raise BackendError(f"dynamixel: no valid answer from servo(s) {missing} on {self.port}")
        self._check_errors({i: got[i][0] for i in self.ids})
        rows = []
        for i in self.ids:
            p = got[i][1]
            rows.append((p[0] | p[1] << 8, p[2] | p[3] << 8, p[4] | p[5] << 8, p[6], p[7]))
        return np.array(rows, dtype=np.int64)

    def _read_one(self, dxl_id: int) -> dict[int, tuple[int, bytes]]:
        return self._ask(instruction_packet(dxl_id, READ, bytes((_STATE_ADDR, _STATE_LEN))), dxl_id,
                         _STATE_LEN, tries=1)

    def _check_errors(self, errors: dict[int, int]) -> None:
        bad = {i: e for i, e in errors.items() if e}
        if not bad:
            return
        self._stats["status_errors"] += 1
        text = "; ".join(f"servo {i}: {', '.join(error_names(e))}" for i, e in bad.items())
        if any(e & HARDWARE_ERRORS for e in bad.values()):
            self._hardware_fault(f"hardware error ({text})")
        raise BackendError(f"dynamixel: error in status ({text})")

    def _hardware_fault(self, reason: str) -> None:
        self.fault = reason
        self._stats["hardware_faults"] += 1
        try:
            self._torque_off()
        except BackendError:
            pass
        raise BackendError(f"dynamixel: {reason}; torque switched off (reconnect to re-enable)")

    def _torque_off(self) -> None:
        self._tx(sync_write_packet(MX_ADDR["torque_enable"], 1, ((i, b"\x00") for i in self.ids)))
        # A broadcast gets no answer; a ping answered after it means the bus has
        # carried it (servos handle packets in order) before the port is closed.
        self._transact(instruction_packet(self.ids[0], PING), {self.ids[0]: 0})

    def _transmit(self, cmd: ServoCommand) -> None:
        items = ((i, int(g).to_bytes(2, "little") + int(v).to_bytes(2, "little"))
                 for i, g, v in zip(self.ids, cmd.goal_ticks, cmd.speed_units, strict=True))
        self._tx(sync_write_packet(MX_ADDR["goal_position"], 4, items))
        self.last_command = cmd

    # -- the interface ------------------------------------------------------------------
    def _usable(self) -> None:
        if self._ser is None:
            raise BackendError("dynamixel: not connected")
        if self.fault is not None:
            raise BackendError(f"dynamixel: {self.fault}; torque is off (reconnect to re-enable)")

    def read(self) -> ArmReading:
        self._usable()
        raw = self._read_state()
        temp = raw[:, 4].astype(np.float64)
        hot = temp > self.config.max_temperature_c
        if hot.any():
            i = int(np.argmax(hot))
            self._hardware_fault(f"servo {self.ids[i]} at {temp[i]:.0f} C, above {self.config.max_temperature_c:.0f} C")
        t = self.clock.now()
        self._present = raw[:, 0].astype(np.float64)
        self._t_read = t
        return ArmReading(
            angles_rad=self.config.ticks_to_rad(raw[:, 0]),
            velocity_rad_s=self._direction * decode_directional(raw[:, 1]) * MX_SPEED_UNIT_RAD_S,
            time_s=t,
            extra={"position_ticks": raw[:, 0], "load_percent": decode_directional(raw[:, 2]) * 0.1,
                   "voltage_v": raw[:, 3] * 0.1, "temperature_c": temp},
        )

    def send(self, velocity_rad_s: np.ndarray) -> np.ndarray:
        self._usable()
        age = self.clock.now() - self._t_read
        if self._present is None or age > self.stale_timeout_s:
            raise BackendError(f"dynamixel: last good reading is {age:.3f} s old; not moving on it")
        cmd = self.commander.command(velocity_rad_s, self._present)
        self._transmit(cmd)
        return cmd.velocity_rad_s

    def hold(self) -> np.ndarray:
        self._usable()
        if self._present is None:
            raise BackendError("dynamixel: no reading yet")
        cmd = self.commander.hold(self._present)
        self._transmit(cmd)
        return cmd.velocity_rad_s


@register_backend("dynamixel")
def _make_dynamixel(config: ArmConfig, **options: Any) -> DynamixelArm:
    return DynamixelArm(config, **options)
