"""A Dynamixel protocol 1.0 bus of MX servos, emulated on a pseudo-terminal.

:meth:`DynamixelBusEmulator.start` opens a pty (``os.openpty``) and answers on
its master side; a host opens :attr:`DynamixelBusEmulator.path` (the slave,
``/dev/pts/N``) as it would a USB2Dynamixel. The baud rate is whatever the
host sets (a pty has none), and answers come at once (or after
``return_delay_s``).

Each servo is an :class:`app.emulators.mx_servo.MxServo` (control table per id,
motion toward the goal at the moving speed while torque is on, temperature,
hardware errors). Instructions answered: PING, READ_DATA, WRITE_DATA,
SYNC_WRITE and BULK_READ; anything else gets the instruction error bit. A bad
instruction checksum gets a status with the checksum bit, as from the
firmware; the status return level (address 16) is honoured.

For tests: every SYNC_WRITE of goal position + moving speed is kept in
:attr:`sync_writes`; :meth:`inject_error` latches hardware error bits on a
servo, :meth:`set_temperature` heats it, :meth:`set_silent` stops a servo (or
all) answering, :meth:`corrupt_next` spoils the checksum of the next answers,
``response_loss`` drops answers at random (seeded).

Standalone: ``python -m app.emulators.dynamixel_emulator`` prints the pty path.
"""

from __future__ import annotations

import argparse
import os
import select
import threading
import time
import tty
from collections import Counter, deque
from typing import NamedTuple

import numpy as np

from app.arms.config import ArmConfig, load_arm_config
from app.arms.protocol_dynamixel import (
    BROADCAST_ID, BULK_READ, PING, READ, SYNC_WRITE, WRITE, Frame, FrameParser, status_packet,
)
from app.emulators.mx_servo import ERR, MxServo, run_until_stopped

__all__ = ["DynamixelBusEmulator", "SyncWrite", "main"]


class SyncWrite(NamedTuple):
    t_s: float
    """time.monotonic() at arrival."""
    goal_ticks: dict[int, int]
    speed_units: dict[int, int]


class DynamixelBusEmulator:
    """MX servos answering protocol 1.0 on a pty (see module docstring)."""

    def __init__(
        self,
        arm: str | ArmConfig = "bento_arm",
        *,
        initial_ticks: dict[int, int] | None = None,
        return_delay_s: float = 0.0,
        response_loss: float = 0.0,
        seed: int = 0,
        keep_writes: int = 100_000,
    ) -> None:
        cfg = arm if isinstance(arm, ArmConfig) else load_arm_config(arm)
        self.config = cfg
        start = initial_ticks or {}
        self.servos = {j.servo_id: MxServo(j.servo_id, j.servo_model or "MX-28",
                                           position=start.get(j.servo_id, j.zero_tick)) for j in cfg.joints}
        self.return_delay_s = float(return_delay_s)
        self.response_loss = float(response_loss)
        self.rng = np.random.default_rng(seed)
        self.sync_writes: deque[SyncWrite] = deque(maxlen=keep_writes)
        self.stats: Counter[str] = Counter()
        self.lock = threading.Lock()
        self._silent: set[int] = set()
        self._corrupt = 0
        self._parser = FrameParser()
        self._master: int | None = None
        self._slave: int | None = None
        self.path = ""
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._t = time.monotonic()

    # -- control ----------------------------------------------------------------------
    def start(self) -> DynamixelBusEmulator:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line editing: bytes pass as they are
        self._master, self._slave = master, slave
        self.path = os.ttyname(slave)
        self._stop.clear()
        self._t = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="dynamixel-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        for fd in (self._master, self._slave):
            if fd is not None:
                os.close(fd)
        self._master = self._slave = None

    def __enter__(self) -> DynamixelBusEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def inject_error(self, servo_id: int, bits: int) -> None:
        """Latch hardware error ``bits`` (e.g. ``ERR["overload"]``) on a servo."""
        with self.lock:
            self.servos[servo_id].raise_error(bits)

    def set_temperature(self, servo_id: int, temperature_c: int) -> None:
        with self.lock:
            self.servos[servo_id].temperature_c = int(temperature_c)

    def set_silent(self, servo_id: int | None, silent: bool = True) -> None:
        """Stop (or resume) answers from one servo (``None``: all of them)."""
        ids = set(self.servos) if servo_id is None else {servo_id}
        with self.lock:
            self._silent = (self._silent | ids) if silent else (self._silent - ids)

    def corrupt_next(self, n: int = 1) -> None:
        """Spoil the checksum of the next ``n`` status packets."""
        with self.lock:
            self._corrupt += int(n)

    # -- truth ------------------------------------------------------------------------
    def positions_ticks(self) -> np.ndarray:
        with self.lock:
            self._advance(time.monotonic())
            return np.array([self.servos[j.servo_id].position for j in self.config.joints])

    def positions_rad(self) -> np.ndarray:
        return self.config.ticks_to_rad(self.positions_ticks())

    def torque(self) -> dict[int, bool]:
        with self.lock:
            return {i: s.torque_on for i, s in self.servos.items()}

    # -- the bus ------------------------------------------------------------------------
    def _advance(self, now: float) -> None:
        dt = now - self._t
        if dt > 0:
            for s in self.servos.values():
                s.advance(dt)
            self._t = now

    def _run(self) -> None:
        master = self._master
        assert master is not None
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([master], [], [], 0.02)
            except (OSError, ValueError):
                return
            if not ready:
                continue
            try:
                data = os.read(master, 4096)
            except OSError:  # no host has the slave open (EIO): wait for one
                time.sleep(0.01)
                continue
            for frame in self._parser.feed(data):
                self._handle(frame)

    def _reply(self, servo: MxServo, error: int, params: bytes = b"", *, instruction: int) -> None:
        level = servo.table[16]
        if level == 0 and instruction != PING or level == 1 and instruction not in (PING, READ):
            return
        if servo.servo_id in self._silent:
            self.stats["withheld"] += 1
            return
        if self.response_loss and self.rng.random() < self.response_loss:
            self.stats["lost"] += 1
            return
        packet = bytearray(status_packet(servo.servo_id, error | servo.hw_error, params))
        if self._corrupt:
            self._corrupt -= 1
            packet[-1] ^= 0xFF
            self.stats["corrupted"] += 1
        if self.return_delay_s:
            time.sleep(self.return_delay_s)
        assert self._master is not None
        os.write(self._master, bytes(packet))
        self.stats["replies"] += 1

    def _handle(self, f: Frame) -> None:
        self.stats["frames"] += 1
        with self.lock:
            self._advance(time.monotonic())
            target = self.servos.get(f.dxl_id)
            if not f.checksum_ok:
                self.stats["bad_checksum"] += 1
                if target is not None:
                    self._reply(target, ERR["checksum"], instruction=f.code)
                return
            if f.dxl_id == BROADCAST_ID:
                self._broadcast(f)
            elif target is not None:
                self._unicast(target, f)
            else:
                self.stats["other_id"] += 1

    def _unicast(self, s: MxServo, f: Frame) -> None:
        p = f.params
        if f.code == PING:
            self._reply(s, 0, instruction=PING)
        elif f.code == READ and len(p) == 2:
            data = s.read(p[0], p[1])
            self._reply(s, ERR["range"] if data is None else 0, data or b"", instruction=READ)
        elif f.code == WRITE and len(p) >= 2:
            self._reply(s, s.write(p[0], p[1:]), instruction=WRITE)
        else:
            self.stats["unsupported"] += 1
            self._reply(s, ERR["instruction"], instruction=f.code)

    def _broadcast(self, f: Frame) -> None:
        p = f.params
        s: MxServo | None
        data: bytes | None
        if f.code == WRITE and len(p) >= 2:
            for s in self.servos.values():
                s.write(p[0], p[1:])
        elif f.code == SYNC_WRITE and len(p) >= 2:
            addr, n = p[0], p[1]
            goals: dict[int, int] = {}
            speeds: dict[int, int] = {}
            for k in range(2, len(p) - n, n + 1):
                sid, data = p[k], p[k + 1:k + 1 + n]
                s = self.servos.get(sid)
                if s is not None and s.write(addr, data):
                    self.stats["refused_by_servo"] += 1
                if addr == 30 and n == 4:
                    goals[sid] = data[0] | data[1] << 8
                    speeds[sid] = data[2] | data[3] << 8
            if goals:
                self.sync_writes.append(SyncWrite(time.monotonic(), goals, speeds))
                if 0 in speeds.values():
                    self.stats["zero_speed_writes"] += 1
        elif f.code == BULK_READ and len(p) >= 1:
            for k in range(1, len(p) - 2, 3):
                n, sid, addr = p[k], p[k + 1], p[k + 2]
                s = self.servos.get(sid)
                if s is not None:
                    data = s.read(addr, n)
                    self._reply(s, ERR["range"] if data is None else 0, data or b"", instruction=READ)
        else:
            self.stats["unsupported"] += 1


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m app.emulators.dynamixel_emulator",
                                description="Emulate a Dynamixel protocol 1.0 bus of MX servos on a pty.")
    p.add_argument("--arm", default="bento_arm", help="arm model under arm_models/ (default: bento_arm)")
    p.add_argument("--return-delay", type=float, default=0.0, help="seconds before each answer")
    p.add_argument("--response-loss", type=float, default=0.0, help="probability of dropping an answer")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    a = p.parse_args(argv)
    emu = DynamixelBusEmulator(a.arm, return_delay_s=a.return_delay, response_loss=a.response_loss, seed=a.seed)
    emu.start()
    print(f"Dynamixel bus emulator on {emu.path} (use --backend dynamixel with port={emu.path}; Ctrl-C stops)",
          flush=True)

    def status() -> str:
        ticks = " ".join(f"{x:.0f}" for x in emu.positions_ticks())
        return f"ticks [{ticks}] torque {emu.torque()} {dict(emu.stats)}"

    return run_until_stopped(emu, a.duration, status)


if __name__ == "__main__":
    raise SystemExit(main())
