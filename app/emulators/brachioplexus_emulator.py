"""brachIOplexus, emulated: the UDP side of the lab's program with MX servos behind it.

It listens for command datagrams on ``command_host:command_port`` (30006),
applies each joint's goal position and moving speed to an emulated MX servo
(:class:`app.emulators.mx_servo.MxServo`: moves toward the goal at the moving
speed, 0 = full speed, as the real servo does) and sends state datagrams to
``client_host:state_port`` (30007) at ``state_rate_hz``, in the real packet
formats (:mod:`app.arms.protocol_bento`).

For tests it keeps every decoded command (:attr:`commands`), counts bad
packets by kind and can misbehave on purpose: drop state or command packets
(``state_loss``/``command_loss``, probabilities), corrupt one byte of a state
packet (``corruption``), fall silent (:meth:`set_silent`), run a servo hot
(:meth:`set_temperature`) or send any raw datagram (:meth:`send_raw`). All
randomness comes from ``seed``.

Run it standalone: ``python -m app.emulators.brachioplexus_emulator --help``.
"""

from __future__ import annotations

import argparse
import socket
import threading
import time
from collections import Counter, deque
from typing import NamedTuple

import numpy as np

from app.arms.config import ArmConfig, load_arm_config
from app.arms.protocol_bento import PacketError, ServoState, decode_command, encode_state
from app.emulators.mx_servo import MxServo, run_until_stopped

__all__ = ["BrachIOplexusEmulator", "ReceivedCommand", "free_udp_port", "main"]


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port nobody holds right now (for tests and demos that must not clash)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class ReceivedCommand(NamedTuple):
    t_s: float
    """time.monotonic() at arrival."""
    goal_ticks: tuple[int, ...]
    speed_units: tuple[int, ...]


class BrachIOplexusEmulator:
    """brachIOplexus with emulated servos (see module docstring)."""

    def __init__(
        self,
        arm: str | ArmConfig = "bento_arm",
        *,
        command_host: str = "127.0.0.1",
        command_port: int = 30006,
        client_host: str = "127.0.0.1",
        state_port: int = 30007,
        state_rate_hz: float = 100.0,
        initial_ticks: dict[int, int] | None = None,
        state_loss: float = 0.0,
        command_loss: float = 0.0,
        corruption: float = 0.0,
        seed: int = 0,
        keep_commands: int = 100_000,
    ) -> None:
        cfg = arm if isinstance(arm, ArmConfig) else load_arm_config(arm)
        self.config = cfg
        start = initial_ticks or {}
        self.servos = {j.servo_id: MxServo(j.servo_id, j.servo_model or "MX-28",
                                           position=start.get(j.servo_id, j.zero_tick)) for j in cfg.joints}
        for s in self.servos.values():
            s.write(24, b"\x01")  # brachIOplexus enables torque when it connects to the arm
        self.command_host, self.command_port = command_host, int(command_port)
        self.client = (client_host, int(state_port))
        self.period_s = 1.0 / float(state_rate_hz)
        self.state_loss, self.command_loss, self.corruption = float(state_loss), float(command_loss), float(corruption)
        self.rng = np.random.default_rng(seed)
        self.commands: deque[ReceivedCommand] = deque(maxlen=keep_commands)
        self.stats: Counter[str] = Counter()
        self.lock = threading.Lock()
        self._silent = False
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._t = time.monotonic()

    # -- control --------------------------------------------------------------------
    def start(self) -> BrachIOplexusEmulator:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind((self.command_host, self.command_port))
        self.command_port = sock.getsockname()[1]
        self._sock = sock
        self._stop.clear()
        self._t = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="brachioplexus-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> BrachIOplexusEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def set_silent(self, silent: bool) -> None:
        """Stop (or resume) sending state, as if brachIOplexus hung."""
        self._silent = bool(silent)

    def set_temperature(self, servo_id: int, temperature_c: int) -> None:
        with self.lock:
            self.servos[servo_id].temperature_c = int(temperature_c)

    def send_raw(self, packet: bytes) -> None:
        """Send any datagram to the client's state port."""
        if self._sock is not None:
            self._sock.sendto(packet, self.client)

    # -- truth ------------------------------------------------------------------------
    def positions_ticks(self) -> np.ndarray:
        """Where the emulated servos are now (float ticks, id order)."""
        with self.lock:
            self._advance(time.monotonic())
            return np.array([self.servos[j.servo_id].position for j in self.config.joints])

    def positions_rad(self) -> np.ndarray:
        return self.config.ticks_to_rad(self.positions_ticks())

    # -- the loop -----------------------------------------------------------------------
    def _advance(self, now: float) -> None:
        dt = now - self._t
        if dt > 0:
            for s in self.servos.values():
                s.advance(dt)
            self._t = now

    def _run(self) -> None:
        sock = self._sock
        assert sock is not None
        next_state = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_state:
                self._send_state(now)
                next_state += self.period_s
                if next_state < now:  # fell behind: stay on the grid, no burst
                    next_state = now + self.period_s
                continue
            sock.settimeout(max(1e-4, next_state - now))
            try:
                data = sock.recv(2048)
            except TimeoutError:
                continue
            except OSError:
                return
            self._on_command(data, time.monotonic())

    def _on_command(self, data: bytes, now: float) -> None:
        self.stats["rx_packets"] += 1
        if self.command_loss and self.rng.random() < self.command_loss:
            self.stats["commands_lost"] += 1
            return
        try:
            entries = decode_command(data, self.config.n_joints)
        except PacketError as e:
            self.stats[f"bad_{e.kind}"] += 1
            return
        goals = tuple(g for g, _ in entries)
        speeds = tuple(v for _, v in entries)
        self.commands.append(ReceivedCommand(now, goals, speeds))
        self.stats["commands"] += 1
        if 0 in speeds:
            self.stats["zero_speed_commands"] += 1
        with self.lock:
            self._advance(now)
            for j, (g, v) in zip(self.config.joints, entries, strict=True):
                if self.servos[j.servo_id].write(30, g.to_bytes(2, "little") + v.to_bytes(2, "little")):
                    self.stats["refused_by_servo"] += 1

    def _send_state(self, now: float) -> None:
        with self.lock:
            self._advance(now)
            states = []
            for j in self.config.joints:
                s = self.servos[j.servo_id]
                t = s.read(36, 8)
                assert t is not None
                states.append(ServoState(j.servo_id, t[0] | t[1] << 8, t[2] | t[3] << 8, t[4] | t[5] << 8, t[7], 0))
        if self._silent:
            self.stats["states_withheld"] += 1
            return
        if self.state_loss and self.rng.random() < self.state_loss:
            self.stats["states_lost"] += 1
            return
        packet = bytearray(encode_state(states))
        if self.corruption and self.rng.random() < self.corruption:
            i = int(self.rng.integers(len(packet)))
            packet[i] ^= 1 << int(self.rng.integers(8))
            self.stats["states_corrupted"] += 1
        if self._sock is not None:
            try:
                self._sock.sendto(bytes(packet), self.client)
                self.stats["states_sent"] += 1
            except OSError:
                self.stats["send_errors"] += 1


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m app.emulators.brachioplexus_emulator",
                                description="Emulate brachIOplexus (UDP) with MX servos.")
    p.add_argument("--arm", default="bento_arm", help="arm model under arm_models/ (default: bento_arm)")
    p.add_argument("--command-host", default="127.0.0.1")
    p.add_argument("--command-port", type=int, default=30006, help="where commands arrive (default 30006)")
    p.add_argument("--client-host", default="127.0.0.1")
    p.add_argument("--state-port", type=int, default=30007, help="where state goes (default 30007)")
    p.add_argument("--rate", type=float, default=100.0, help="state packets per second (default 100)")
    p.add_argument("--state-loss", type=float, default=0.0, help="probability of dropping a state packet")
    p.add_argument("--command-loss", type=float, default=0.0, help="probability of dropping a command")
    p.add_argument("--corruption", type=float, default=0.0, help="probability of corrupting a state packet")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    a = p.parse_args(argv)
    emu = BrachIOplexusEmulator(
        a.arm, command_host=a.command_host, command_port=a.command_port, client_host=a.client_host,
        state_port=a.state_port, state_rate_hz=a.rate, state_loss=a.state_loss, command_loss=a.command_loss,
        corruption=a.corruption, seed=a.seed)
    emu.start()
    print(f"brachIOplexus emulator: commands on {a.command_host}:{emu.command_port}, "
          f"state to {a.client_host}:{a.state_port} at {a.rate:g} Hz (Ctrl-C stops)", flush=True)

    def status() -> str:
        ticks = " ".join(f"{x:.0f}" for x in emu.positions_ticks())
        return f"ticks [{ticks}] {dict(emu.stats)}"

    return run_until_stopped(emu, a.duration, status)


if __name__ == "__main__":
    raise SystemExit(main())
