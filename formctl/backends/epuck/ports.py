"""Serial ports of the e-puck driver: opening a port or pyserial URL, listing this machine's ports,
and telling the robot's USB port from its programmer's.

A port is a device name — ``/dev/ttyACM0`` or ``/dev/serial/by-id/…`` on Linux, ``/dev/cu.*``
on macOS (``/dev/cu.usbmodem1411``; the call-out device, not the ``/dev/tty.*`` that waits for
carrier), ``COM3`` on Windows — or any pyserial URL (``hwgrep://0483:5740``,
``socket://127.0.0.1:7777``, ``loop://`` …). `open_port` opens it at
115200 8N1 with no flow control, exclusive where the port type supports it (a native port: a
second program cannot open it too). pyserial is imported where a port is opened or listed: on
a system without its native backend (`formctl.posix`) the rest of formctl still imports.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

ROBOT_VID_PID = (0x0483, 0x5740)
"""USB id of the e-puck2's main processor (the robot, selector 8)."""
PROGRAMMER_VID_PID = (0x1D50, 0x6018)
"""USB id of the e-puck2's on-board programmer (a GDB port and a serial monitor: not the robot)."""
BAUDRATE = 115200


def open_port(url: str, timeout: float) -> Any:
    """Open ``url`` at 115200 8N1, exclusive where possible; reads wait ``timeout`` [s], writes
    at least 0.5 s. Raises what pyserial raises (`serial.SerialException`, OSError, ValueError).
    """
    import serial  # pyserial

    ser = serial.serial_for_url(url, do_not_open=True)
    ser.baudrate = BAUDRATE
    ser.bytesize = serial.EIGHTBITS
    ser.parity = serial.PARITY_NONE
    ser.stopbits = serial.STOPBITS_ONE
    ser.xonxoff = ser.rtscts = ser.dsrdtr = False
    ser.timeout = timeout
    ser.write_timeout = max(timeout, 0.5)
    if isinstance(ser, serial.Serial):  # a native port: lock out a second user
        ser.exclusive = True
    ser.open()
    return ser


@dataclass(frozen=True)
class PortInfo:
    """One serial port of this machine; ``role`` names e-puck2 robots and programmers."""

    device: str
    vid: int | None
    pid: int | None
    description: str
    serial_number: str | None

    @property
    def vid_pid(self) -> str:
        return "" if self.vid is None or self.pid is None else f"{self.vid:04x}:{self.pid:04x}"

    @property
    def role(self) -> str:
        if (self.vid, self.pid) == ROBOT_VID_PID:
            return "e-puck2 robot"
        if (self.vid, self.pid) == PROGRAMMER_VID_PID:
            return "e-puck2 programmer (not the robot)"
        return ""


def list_ports() -> list[PortInfo]:
    """Serial ports with their USB ids, sorted by device name."""
    import serial.tools.list_ports

    return sorted(
        (
            PortInfo(p.device, p.vid, p.pid, p.description or "", p.serial_number)
            for p in serial.tools.list_ports.comports()
        ),
        key=lambda p: p.device,
    )


def programmer_warning(device: str, ports: Sequence[PortInfo] | None = None) -> str | None:
    """A warning when ``device`` is the e-puck2's programmer rather than the robot, else None."""
    if "://" in device:
        return None
    real = os.path.realpath(device)
    for p in list_ports() if ports is None else ports:
        same = p.device in (device, real) or os.path.realpath(p.device) == real
        if same and (p.vid, p.pid) == PROGRAMMER_VID_PID:
            return (
                f"{device} is the e-puck2's programmer (USB {p.vid_pid}), not the robot "
                f"(0483:5740); see formctl drive --list-ports"
            )
    return None
