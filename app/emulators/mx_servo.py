"""An emulated Dynamixel MX servo in joint mode: control table and motion.

The control table is the MX protocol 1.0 one (EEPROM 0-23, RAM 24-73).
Motion: with torque on, the position moves toward the goal at the moving
speed (0 = no limit, i.e. the model's no-load speed; never faster than that)
and stops on it. Present position, speed, load, voltage and temperature are
kept in the table. Hardware errors (overheating above the temperature limit,
injected overload or voltage errors) are latched in :attr:`MxServo.hw_error`
and, where the alarm-shutdown mask says so, switch the torque off, as the
firmware does until a reboot.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any
from collections.abc import Callable

__all__ = ["MxServo", "MX_MODELS", "ADDR", "ERR"]


@dataclass(frozen=True)
class _Model:
    number: int
    no_load_rpm: float


MX_MODELS = {"MX-28": _Model(29, 55.0), "MX-64": _Model(310, 63.0), "MX-106": _Model(320, 45.0)}

ADDR = {
    "model_number": 0, "firmware": 2, "id": 3, "baud_rate": 4, "return_delay": 5,
    "cw_angle_limit": 6, "ccw_angle_limit": 8, "temperature_limit": 11, "min_voltage": 12,
    "max_voltage": 13, "max_torque": 14, "status_return_level": 16, "alarm_led": 17,
    "alarm_shutdown": 18, "torque_enable": 24, "led": 25, "goal_position": 30,
    "moving_speed": 32, "torque_limit": 34, "present_position": 36, "present_speed": 38,
    "present_load": 40, "present_voltage": 42, "present_temperature": 43, "registered": 44,
    "moving": 46, "lock": 47, "punch": 48, "goal_acceleration": 73,
}
"""MX control table addresses (protocol 1.0)."""

ERR = {"voltage": 1, "angle_limit": 2, "overheating": 4, "range": 8, "checksum": 16, "overload": 32,
       "instruction": 64}
"""Status packet error bits."""

TABLE_SIZE = 74
_WRITABLE = set(range(3, 19)) | set(range(24, 36)) | {47, 48, 49, 73}
_WORDS = {6, 8, 14, 30, 32, 34, 48}
"""Two-byte registers whose value is range-checked as a whole."""
_TICKS_PER_UNIT_S = 0.114 * 4096 / 60.0


class MxServo:
    """One emulated MX servo (see module docstring)."""

    def __init__(self, servo_id: int, model: str = "MX-28", *, position: int = 2048,
                 temperature_c: int = 35, voltage_dv: int = 120) -> None:
        m = MX_MODELS.get(model, MX_MODELS["MX-28"])
        self.model = m
        t = bytearray(TABLE_SIZE)
        self.table = t
        self._put(0, m.number, 2)
        t[2], t[3], t[4], t[5] = 36, servo_id, 1, 250
        self._put(6, 0, 2)
        self._put(8, 4095, 2)
        t[11], t[12], t[13] = 80, 60, 160
        self._put(14, 1023, 2)
        t[16], t[17], t[18] = 2, 36, 36
        self._put(30, position, 2)
        self._put(34, 1023, 2)
        self._put(48, 0, 2)
        self.position = float(position)
        self.speed_ticks_s = 0.0
        self.temperature_c = int(temperature_c)
        self.voltage_dv = int(voltage_dv)
        self.hw_error = 0
        """Latched hardware error bits (voltage, overheating, overload)."""
        self._sync_present()

    # -- table ----------------------------------------------------------------------
    def _put(self, addr: int, value: int, n: int) -> None:
        self.table[addr:addr + n] = int(value).to_bytes(n, "little")

    def _get(self, addr: int, n: int = 2) -> int:
        return int.from_bytes(self.table[addr:addr + n], "little")

    @property
    def servo_id(self) -> int:
        return self.table[3]

    @property
    def torque_on(self) -> bool:
        return bool(self.table[24])

    @property
    def goal(self) -> int:
        return self._get(30)

    @property
    def moving_speed(self) -> int:
        return self._get(32)

    def read(self, addr: int, n: int) -> bytes | None:
        """``n`` bytes from ``addr``; None if that runs off the table (range error)."""
        if addr < 0 or n < 1 or addr + n > TABLE_SIZE:
            return None
        self._sync_present()
        return bytes(self.table[addr:addr + n])

    def write(self, addr: int, data: bytes) -> int:
        """Write ``data`` at ``addr``; returns the status error bits (0 if applied).

        Like the firmware: an out-of-range value (goal beyond 4095 or the angle
        limits, speed beyond 1023, ...) is refused as a whole with the range or
        angle-limit bit; read-only addresses are skipped.
        """
        if addr < 0 or addr + len(data) > TABLE_SIZE:
            return ERR["range"]
        new = bytearray(self.table)
        for i, b in enumerate(data):
            if addr + i in _WRITABLE:
                new[addr + i] = b
        err = self._check(new)
        if err:
            return err
        was_on = self.torque_on
        self.table[:] = new
        if self.torque_on and not was_on and self.hw_error & self.table[18]:
            self.table[24] = 0  # torque stays off until a reboot clears the error
        return 0

    def _check(self, t: bytearray) -> int:
        def word(a: int) -> int:
            return t[a] | (t[a + 1] << 8)

        if word(30) > 4095 or word(32) > 1023 or word(34) > 1023 or word(6) > 4095 or word(8) > 4095:
            return ERR["range"]
        if t[24] > 1 or t[16] > 2:
            return ERR["range"]
        cw, ccw = word(6), word(8)
        if (cw or ccw) and not cw <= word(30) <= ccw and word(30) != self.goal:
            return ERR["angle_limit"]
        return 0

    # -- physics ----------------------------------------------------------------------
    def max_units(self) -> float:
        return self.model.no_load_rpm / 0.114

    def advance(self, dt_s: float) -> None:
        """Move for ``dt_s`` seconds."""
        if dt_s <= 0:
            return
        if self.temperature_c > self.table[11]:
            self.raise_error(ERR["overheating"])
        if not self.table[12] <= self.voltage_dv <= self.table[13]:
            self.raise_error(ERR["voltage"])
        if not self.torque_on:
            self.speed_ticks_s = 0.0
            self._sync_present()
            return
        units = self.moving_speed or self.max_units()
        rate = min(units, self.max_units()) * _TICKS_PER_UNIT_S
        gap = self.goal - self.position
        if abs(gap) <= rate * dt_s:  # arrives within this interval and stops there
            self.position = float(self.goal)
            self.speed_ticks_s = 0.0
        else:
            self.position += math.copysign(rate * dt_s, gap)
            self.speed_ticks_s = math.copysign(rate, gap)
        self._sync_present()

    def raise_error(self, bits: int) -> None:
        """Latch hardware error ``bits``; torque off where alarm shutdown says so."""
        self.hw_error |= bits
        if self.hw_error & self.table[18]:
            self.table[24] = 0

    def reboot(self) -> None:
        self.hw_error = 0

    def _sync_present(self) -> None:
        p = min(4095, max(0, int(round(self.position))))
        self._put(36, p, 2)
        units = min(1023, int(round(abs(self.speed_ticks_s) / _TICKS_PER_UNIT_S)))
        self._put(38, units | (0x400 if self.speed_ticks_s < 0 else 0), 2)
        self._put(40, 0, 2)
        self.table[42] = min(255, self.voltage_dv)
        self.table[43] = min(255, max(0, self.temperature_c))
        self.table[46] = int(self.speed_ticks_s != 0.0)

    @property
    def present_ticks(self) -> int:
        return self._get(36)


def run_until_stopped(emulator: Any, duration_s: float | None, status: Callable[[], str]) -> int:
    """The emulator command lines' main loop: print ``status()`` once a second until
    ``duration_s`` has passed (None: until Ctrl-C), then stop the emulator."""
    t_end = None if duration_s is None else time.monotonic() + duration_s
    try:
        while t_end is None or time.monotonic() < t_end:
            time.sleep(1.0 if t_end is None else max(0.0, min(1.0, t_end - time.monotonic())))
            print(status(), flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        emulator.stop()
    return 0
