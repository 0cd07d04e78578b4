"""The brachIOplexus emulator on its own: real packets both ways, servos moving at the
commanded speed (and at full speed for speed 0, as the real servos do), misbehaviour."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator

import numpy as np
import pytest

from app.arms.protocol_bento import decode_state, encode_command
from app.emulators.brachioplexus_emulator import BrachIOplexusEmulator, free_udp_port, main
from tests.waiting import wait_until

TICKS_PER_UNIT_S = 0.114 * 4096 / 60


@pytest.fixture
def client() -> Iterator[tuple[BrachIOplexusEmulator, socket.socket]]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.5)
    emu = BrachIOplexusEmulator("bento_arm", command_port=0, state_port=sock.getsockname()[1]).start()
    yield emu, sock
    emu.stop()
    sock.close()


def command(emu: BrachIOplexusEmulator, sock: socket.socket, goals: list[int], speeds: list[int]) -> None:
    sock.sendto(encode_command(goals, speeds), ("127.0.0.1", emu.command_port))


def test_state_packets_describe_every_servo(client) -> None:  # type: ignore[no-untyped-def]
    emu, sock = client
    states = decode_state(sock.recv(2048))
    assert [s.servo_id for s in states] == [1, 2, 3, 4, 5]
    assert all(s.position == 2048 and s.temperature == 35 for s in states)


def test_servos_move_at_the_commanded_speed_and_zero_means_full_speed(client) -> None:  # type: ignore[no-untyped-def]
    emu, sock = client
    t_sent = time.monotonic()
    command(emu, sock, [2148, 2148, 2048, 2048, 2048], [10, 0, 1, 1, 1])
    wait_until(lambda: len(emu.commands) == 1, 1.0, "the emulator received the command")
    t_seen = time.monotonic()
    time.sleep(0.1)  # the servos move for 0.1 s of real time: the emulated speed is the subject
    t_read = time.monotonic()
    q = emu.positions_ticks()
    t_after = time.monotonic()
    # The motion started between sending and seeing the command, and was read between
    # t_read and t_after: the commanded speed over that time, within 3 ticks (as before,
    # but against the time that really passed, not the 0.1 s asked of sleep).
    rate = 10 * TICKS_PER_UNIT_S
    assert rate * (t_read - t_seen) - 3 <= q[0] - 2048 <= rate * (t_after - t_sent) + 3, (q[0], t_read - t_seen)
    assert q[1] == 2148  # MX-106 at its no-load speed: 100 ticks in ~30 ms
    assert emu.stats["zero_speed_commands"] == 1
    assert emu.commands[-1].speed_units == (10, 0, 1, 1, 1)


def test_bad_commands_are_counted_not_applied(client) -> None:  # type: ignore[no-untyped-def]
    emu, sock = client
    good = bytearray(encode_command([2100] * 5, [10] * 5))
    good[-1] ^= 1
    sock.sendto(bytes(good), ("127.0.0.1", emu.command_port))
    command(emu, sock, [2100] * 4, [10] * 4)  # four joints for a five-joint arm
    wait_until(lambda: emu.stats["bad_checksum"] + emu.stats["bad_length"] >= 2, 1.0,
               lambda: f"both bad commands counted: {emu.stats}")
    assert emu.stats["bad_checksum"] == 1 and emu.stats["bad_length"] == 1
    assert len(emu.commands) == 0 and (emu.positions_ticks() == 2048).all()


def test_silence_loss_and_corruption() -> None:
    port = free_udp_port()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", port))
        sock.settimeout(0.05)
        with BrachIOplexusEmulator("bento_arm", command_port=0, state_port=port, state_loss=0.3,
                                   corruption=0.3, seed=1) as emu:
            # 30 state periods (0.3 s at 100 Hz): the loss ratio below is over that many packets.
            wait_until(lambda: emu.stats["states_sent"] + emu.stats["states_lost"] >= 30, 5.0,
                       lambda: f"30 state packets: {emu.stats}")
            emu.set_silent(True)
            time.sleep(0.05)  # a packet the send thread had already started may still arrive: drained below
            while True:  # drain
                try:
                    sock.recv(2048)
                except socket.timeout:
                    break
            with pytest.raises(socket.timeout):
                sock.recv(2048)
            s = emu.stats
    assert s["states_lost"] > 0 and s["states_corrupted"] > 0 and s["states_withheld"] > 0
    sent, lost = s["states_sent"], s["states_lost"]
    assert 0.15 < lost / (sent + lost) < 0.45


def test_command_line_runs_for_a_while(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--duration", "0.01", "--command-port", "0", "--state-port", str(free_udp_port())]) == 0
    assert "brachIOplexus emulator" in capsys.readouterr().out


def test_positions_in_radians_follow_the_calibration() -> None:
    emu = BrachIOplexusEmulator("bento_arm", initial_ticks={1: 2048 + 1024})
    np.testing.assert_allclose(emu.positions_rad()[0], np.pi / 2)
