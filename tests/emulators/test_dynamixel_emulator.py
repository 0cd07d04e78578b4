"""The Dynamixel bus emulator speaks protocol 1.0 as servos do: checked byte for byte
on a raw pty, and, when it is installed, by ROBOTIS' own dynamixel-sdk as the host."""

from __future__ import annotations

import os
import select
import time
from collections.abc import Iterator

import pytest

from app.arms.protocol_dynamixel import (
    PING, READ, WRITE, FrameParser, bulk_read_packet, instruction_packet, status_packet, sync_write_packet,
)
from app.emulators.dynamixel_emulator import DynamixelBusEmulator, main
from app.emulators.mx_servo import ERR
from tests.waiting import wait_until


@pytest.fixture
def bus() -> Iterator[tuple[DynamixelBusEmulator, int]]:
    emu = DynamixelBusEmulator("bento_arm", initial_ticks={1: 1500}).start()
    fd = os.open(emu.path, os.O_RDWR | os.O_NOCTTY)
    yield emu, fd
    os.close(fd)
    emu.stop()


def ask(fd: int, packet: bytes, n_frames: int = 1, timeout_s: float = 0.5) -> list:  # type: ignore[type-arg]
    os.write(fd, packet)
    p, frames = FrameParser(), []
    end = time.monotonic() + timeout_s
    while len(frames) < n_frames and time.monotonic() < end:
        if select.select([fd], [], [], 0.02)[0]:
            frames += p.feed(os.read(fd, 1024))
    return frames


def test_ping_read_write_answer_like_a_servo(bus) -> None:  # type: ignore[no-untyped-def]
    emu, fd = bus
    (f,) = ask(fd, instruction_packet(1, PING))
    assert (f.dxl_id, f.code, f.params, f.checksum_ok) == (1, 0, b"", True)
    (f,) = ask(fd, instruction_packet(1, READ, bytes((36, 2))))
    assert f.params == (1500).to_bytes(2, "little")
    (f,) = ask(fd, instruction_packet(2, WRITE, bytes((24, 1))))
    assert f.code == 0 and emu.torque()[2]


def test_unknown_ids_and_broadcasts_get_no_answer(bus) -> None:  # type: ignore[no-untyped-def]
    emu, fd = bus
    assert ask(fd, instruction_packet(9, PING), timeout_s=0.1) == []
    assert ask(fd, instruction_packet(0xFE, WRITE, bytes((24, 1))), timeout_s=0.1) == []
    assert all(emu.torque().values())


def test_a_bad_instruction_checksum_gets_the_checksum_error(bus) -> None:  # type: ignore[no-untyped-def]
    emu, fd = bus
    bad = bytearray(instruction_packet(1, PING))
    bad[-1] ^= 0x0F
    (f,) = ask(fd, bytes(bad))
    assert f.code == ERR["checksum"]


def test_bulk_read_answers_in_the_listed_order(bus) -> None:  # type: ignore[no-untyped-def]
    emu, fd = bus
    frames = ask(fd, bulk_read_packet([(3, 36, 2), (1, 36, 2), (2, 43, 1)]), n_frames=3)
    assert [f.dxl_id for f in frames] == [3, 1, 2]
    assert frames[1].params == (1500).to_bytes(2, "little") and frames[2].params == bytes([35])


def test_sync_write_moves_servos_and_is_recorded(bus) -> None:  # type: ignore[no-untyped-def]
    emu, fd = bus
    ask(fd, instruction_packet(0xFE, WRITE, bytes((24, 1))), timeout_s=0.05)
    os.write(fd, sync_write_packet(30, 4, [(1, (1600).to_bytes(2, "little") + (100).to_bytes(2, "little"))]))
    # Sync writes get no answer: wait (at most the 0.3 s this test always gave) for the move.
    wait_until(lambda: bool(emu.sync_writes) and emu.positions_ticks()[0] == 1600, 0.3,
               lambda: f"servo 1 at 1600: {emu.positions_ticks()[0]}, writes {emu.sync_writes}")
    assert emu.sync_writes[-1].goal_ticks == {1: 1600} and emu.sync_writes[-1].speed_units == {1: 100}
    assert emu.positions_ticks()[0] == 1600  # 100 units = 778 ticks/s: there within 0.13 s


def test_hardware_errors_appear_in_every_status(bus) -> None:  # type: ignore[no-untyped-def]
    emu, fd = bus
    emu.inject_error(2, ERR["overload"])
    (f,) = ask(fd, instruction_packet(2, PING))
    assert f.code == ERR["overload"]
    (f,) = ask(fd, status_packet(1, 0))  # code 0 is no instruction
    assert f.code == ERR["instruction"]


def test_the_vendor_sdk_talks_to_the_emulator() -> None:
    sdk = pytest.importorskip("dynamixel_sdk")
    with DynamixelBusEmulator("bento_arm", initial_ticks={2: 2222}) as emu:
        port = sdk.PortHandler(emu.path)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = sdk.PacketHandler(1.0)
        try:
            model, res, err = ph.ping(port, 2)
            assert (res, err, model) == (sdk.COMM_SUCCESS, 0, 320)  # an MX-106
            assert ph.write1ByteTxRx(port, 2, 24, 1)[0] == sdk.COMM_SUCCESS
            pos, res, err = ph.read2ByteTxRx(port, 2, 36)
            assert (pos, res, err) == (2222, sdk.COMM_SUCCESS, 0)
            # (GroupBulkRead is not checked: in dynamixel-sdk 4.1.0 it raises a TypeError
            # for protocol 1.0 before sending anything.)
            sync = sdk.GroupSyncWrite(port, ph, 30, 4)
            assert sync.addParam(2, bytes((0xB0, 0x08, 50, 0)))  # goal 2224, speed 50
            assert sync.txPacket() == sdk.COMM_SUCCESS
            # No answer to a sync write: read until the servo is there (2 ticks, ~5 ms), at most 0.05 s.
            wait_until(lambda: ph.read2ByteTxRx(port, 2, 36)[0] == 2224, 0.05, "servo 2 at 2224", every_s=0.005)
        finally:
            port.closePort()


def test_command_line_runs_for_a_while(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--duration", "0.01"]) == 0
    assert "/dev/pts/" in capsys.readouterr().out
