"""``rollerctl teleop``: drive the object from the keyboard (or a 6-DoF mouse).

Usage::

    rollerctl teleop [--linear 0.01] [--angular 0.5] [--repeat-delay 0.7] [--spacemouse]
        [--connect tcp/127.0.0.1:PORT] [--prefix rollerctl/hand0]

Keys (twist of the object's centre in the palm frame G, Z_G up)::

    w / s   +T_Y / -T_Y        i / k   +R_X / -R_X
    d / a   +T_X / -T_X        l / j   +R_Y / -R_Y
    r / f   +T_Z / -T_Z        o / u   +R_Z / -R_Z
    1..6    configuration HHx VVx PPx VVH VVV HHH (Table II)
    + / -   speed up / down (x1.5)        space   stop        q   quit

A key moves its axis while it is held. A terminal only reports key presses: the first one,
then, after its key-repeat delay, repeats at 25-40 Hz. So an axis stays active for
``--repeat-delay`` after a first press (it covers the delay before the repeats start; a
tapped key moves this long) and for :data:`REPEAT_HOLD_S` after a repeat (a released key
stops within that). Meanwhile the twist is published at :data:`PUBLISH_HZ`, well inside
the controller's 0.2 s watchdog, so a held key does not stutter. When nothing is held, a
few zero twists are sent and the command goes quiet (other clients may drive). Space stops
at once; leaving (q, Ctrl-C, SIGTERM) sends zero twists.

``--spacemouse``: a 3Dconnexion 6-DoF mouse through ``pyspacemouse`` (optional; install it
with ``pip install pyspacemouse``): its six axes, each in [-1, 1], scale the twist at the
current speed; the keys still work. A status line shows the twist, the speed and the
controller's configuration, goal and transition progress.

Exit codes: 0 done, 1 the session could not be opened, 2 invalid arguments or no terminal.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import select
import signal
import sys
import termios
import time
import tty
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from rollerctl.arguments import Parser, positive_float
from rollerctl.configurations import MODES
from rollerctl.controller_status import parse
from rollerctl.exceptions import MissingOptionalDependency, UsageError
from rollerctl.messages import MAX_ANGULAR_RAD_S, MAX_LINEAR_M_S, ModeCommand, Status, Twist
from rollerctl.transport import (
    Keys,
    Latest,
    MessagePublisher,
    add_zenoh_arguments,
    config_from_args,
    open_session,
)

__all__ = [
    "AXIS_KEYS",
    "HELP",
    "MODE_KEYS",
    "PUBLISH_HZ",
    "REDRAW_S",
    "REPEAT_HOLD_S",
    "SPACEMOUSE_DEADBAND",
    "SPEED_STEP",
    "STOP_REPEATS",
    "HeldAxes",
    "Speeds",
    "Teleop",
    "build_parser",
    "main",
    "open_spacemouse",
    "spacemouse_axes",
]

PUBLISH_HZ = 50.0  # [Hz] twist rate while an axis is active (controller watchdog 0.2 s)
REPEAT_HOLD_S = 0.15  # [s] an axis stays active this long after a key repeat
STOP_REPEATS = 3  # zero twists sent when the last axis goes idle
REDRAW_S = 0.1  # [s] the status line is redrawn at most this often, when it changes
SPEED_STEP = 1.5  # factor of + and -
SPACEMOUSE_DEADBAND = 0.05  # |axis| below this reads as 0

#: key -> (axis of [vx, vy, vz, wx, wy, wz], sign)
AXIS_KEYS: dict[str, tuple[int, float]] = {
    "d": (0, 1.0),
    "a": (0, -1.0),
    "w": (1, 1.0),
    "s": (1, -1.0),
    "r": (2, 1.0),
    "f": (2, -1.0),
    "i": (3, 1.0),
    "k": (3, -1.0),
    "l": (4, 1.0),
    "j": (4, -1.0),
    "o": (5, 1.0),
    "u": (5, -1.0),
}
MODE_KEYS: dict[str, str] = {str(i + 1): mode for i, mode in enumerate(MODES)}
HELP = (
    "teleop keys (palm frame G): w/s ±T_Y  d/a ±T_X  r/f ±T_Z  i/k ±R_X  l/j ±R_Y  o/u ±R_Z  "
    f"1-6 {' '.join(MODES)}  +/- speed  space stop  q quit"
)


@dataclass
class HeldAxes:
    """Which axes the keys hold now, from the times of their presses.

    Attributes:
        repeat_delay_s: How long an axis stays active after a first press [s].
        repeat_hold_s: How long it stays active after a repeat [s].
    """

    repeat_delay_s: float
    repeat_hold_s: float = REPEAT_HOLD_S
    _until: dict[int, tuple[float, float]] = field(default_factory=dict)  # axis: (sign, t_end)
    _last_key: dict[int, tuple[str, float]] = field(default_factory=dict)  # axis: (key, t)

    def press(self, key: str, now_s: float) -> None:
        """A key event: a first press, or a repeat of the same key on its axis."""
        axis, sign = AXIS_KEYS[key]
        previous = self._last_key.get(axis)
        repeat = (
            previous is not None
            and previous[0] == key
            and now_s - previous[1] <= self.repeat_delay_s
            and self.active(now_s)[axis] != 0.0
        )
        hold_s = self.repeat_hold_s if repeat else self.repeat_delay_s
        self._until[axis] = (sign, now_s + hold_s)
        self._last_key[axis] = (key, now_s)

    def active(self, now_s: float) -> list[float]:
        """Sign (-1, 0, +1) of each of the six axes now."""
        signs = [0.0] * 6
        for axis, (sign, until) in self._until.items():
            if now_s < until:
                signs[axis] = sign
        return signs

    def clear(self) -> None:
        """Release every axis (the stop key)."""
        self._until.clear()
        self._last_key.clear()


@dataclass
class Speeds:
    """Linear [m/s] and angular [rad/s] speed of a held axis, stepped by + and -."""

    linear_m_s: float
    angular_rad_s: float

    def step(self, factor: float) -> None:
        """Scale both speeds, within [1 mm/s, half the protocol's bound] (angular alike)."""
        self.linear_m_s = min(max(self.linear_m_s * factor, 1e-3), MAX_LINEAR_M_S / 2)
        self.angular_rad_s = min(max(self.angular_rad_s * factor, 0.02), MAX_ANGULAR_RAD_S / 2)

    def twist(self, axes: list[float]) -> list[float]:
        """The six components for axis values in [-1, 1]."""
        return [a * (self.linear_m_s if i < 3 else self.angular_rad_s) for i, a in enumerate(axes)]


def spacemouse_axes(values: list[float]) -> list[float]:
    """A 3Dconnexion state as the six twist axes of G, clipped, with a deadband.

    ``[x, y, z, roll, pitch, yaw]``, each in [-1, 1], become ``[T_X, T_Y, T_Z, R_X, R_Y,
    R_Z]``; values below :data:`SPACEMOUSE_DEADBAND` (the resting drift) read as 0. The
    device's axes are taken as pyspacemouse reports them (not checked against a
    device here: none is attached to the machines the tests run on).
    """
    return [0.0 if abs(v) < SPACEMOUSE_DEADBAND else max(-1.0, min(1.0, float(v))) for v in values]


def open_spacemouse() -> Callable[[], list[float]]:
    """A reader of the first 3Dconnexion device's six axes.

    Raises:
        MissingOptionalDependency: pyspacemouse is not installed.
        UsageError: No device could be opened.
    """
    try:
        import pyspacemouse  # optional: pip install pyspacemouse
    except ImportError:
        raise MissingOptionalDependency(
            "--spacemouse needs pyspacemouse: pip install pyspacemouse"
        ) from None
    device = pyspacemouse.open()
    if not device:
        raise UsageError("--spacemouse: no 3Dconnexion device could be opened")
    reader = device if hasattr(device, "read") else pyspacemouse

    def read() -> list[float]:
        s = reader.read()
        return spacemouse_axes([s.x, s.y, s.z, s.roll, s.pitch, s.yaw])

    return read


@contextlib.contextmanager
def _cbreak(fd: int) -> Iterator[None]:
    """Keys one at a time, not echoed; Ctrl-C still interrupts; restored on exit."""
    saved = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)
        yield
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    parser = Parser(prog="rollerctl teleop", description="Drive the object from the keyboard.")
    parser.add_argument(
        "--linear", type=positive_float, default=0.01, help="speed of a T key [m/s] (0.01)"
    )
    parser.add_argument(
        "--angular", type=positive_float, default=0.5, help="speed of an R key [rad/s] (0.5)"
    )
    parser.add_argument(
        "--repeat-delay",
        type=positive_float,
        default=0.7,
        metavar="S",
        help="the terminal's key-repeat delay [s]: a first press moves this long (0.7)",
    )
    parser.add_argument(
        "--spacemouse", action="store_true", help="also read a 3Dconnexion 6-DoF mouse"
    )
    return add_zenoh_arguments(parser)


class Teleop:
    """The loop: keys in, twists and mode commands out, a status line."""

    def __init__(self, args: argparse.Namespace, keys: Keys) -> None:
        self.keys = keys
        self.held = HeldAxes(args.repeat_delay)
        self.speeds = Speeds(min(args.linear, MAX_LINEAR_M_S / 2), args.angular)
        self.mouse: Callable[[], list[float]] | None = None
        self.quit = False
        self._idle_zeros = STOP_REPEATS  # zero twists still to send when idle

    def on_key(self, key: str, now_s: float, mode_pub: MessagePublisher) -> None:
        """Act on one key."""
        if key in AXIS_KEYS:
            self.held.press(key, now_s)
        elif key == " ":
            self.held.clear()
            self._idle_zeros = STOP_REPEATS
        elif key in MODE_KEYS:
            mode_pub.put(ModeCommand(mode=MODE_KEYS[key]))
        elif key in "+=":
            self.speeds.step(SPEED_STEP)
        elif key in "-_":
            self.speeds.step(1.0 / SPEED_STEP)
        elif key in "qQ\x04":
            self.quit = True

    def twist(self, now_s: float) -> list[float]:
        """The twist to command now: held keys, plus the mouse where one is read."""
        axes = self.held.active(now_s)
        if self.mouse is not None:
            axes = [k if k != 0.0 else m for k, m in zip(axes, self.mouse(), strict=True)]
        return self.speeds.twist(axes)

    def publish(self, twist: list[float], twist_pub: MessagePublisher) -> None:
        """Send the twist if it moves, or one of the zeros that follow the last motion."""
        if any(twist):
            self._idle_zeros = STOP_REPEATS
        elif self._idle_zeros > 0:
            self._idle_zeros -= 1
        else:
            return
        twist_pub.put(Twist(linear=twist[:3], angular=twist[3:]))

    def status_line(self, twist: list[float], status: Status | None) -> str:
        """One line: the twist, the speeds and the controller's state."""
        st = parse(status) if status is not None else None
        controller = (
            f"{st.active}→{st.goal} {100 * st.progress:.0f} % {st.loop}"
            if st is not None and st.goal != st.active
            else (f"{st.active} {st.loop}" if st is not None else "no controller status")
        )
        v_mm_s = " ".join(f"{1e3 * v:+.1f}" for v in twist[:3])
        w_rad_s = " ".join(f"{w:+.2f}" for w in twist[3:])
        return (
            f"v [{v_mm_s}] mm/s  ω [{w_rad_s}] rad/s  speed {1e3 * self.speeds.linear_m_s:.1f} "
            f"mm/s {self.speeds.angular_rad_s:.2f} rad/s  controller: {controller}"
        )


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rollerctl teleop``."""
    args = build_parser().parse_args(argv)
    try:
        keys = Keys(args.prefix)
        config = config_from_args(args)
    except (UsageError, ValueError) as error:
        print(f"rollerctl teleop: error: {error}", file=sys.stderr)
        return 2
    fd = sys.stdin.fileno()
    if not os.isatty(fd):
        print(
            "rollerctl teleop: error: stdin is not a terminal (keys come from one)", file=sys.stderr
        )
        return 2
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    teleop = Teleop(args, keys)
    if args.spacemouse:
        teleop.mouse = open_spacemouse()
    previous = signal.signal(signal.SIGTERM, lambda *_: setattr(teleop, "quit", True))
    try:
        with open_session(config) as session, _cbreak(fd):
            _run(teleop, session, keys, fd)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        print(file=sys.stderr)
    return 0


def _run(teleop: Teleop, session, keys: Keys, fd: int) -> None:
    """Read keys, publish, redraw, until quit; leave with zero twists."""
    twist_pub = MessagePublisher(session, keys.cmd_twist)
    mode_pub = MessagePublisher(session, keys.cmd_mode)
    status = Latest(Status, source=keys.status("controller"))
    subscriber = session.declare_subscriber(keys.status("controller"), status)
    print(HELP, file=sys.stderr)
    period_s = 1.0 / PUBLISH_HZ
    next_s = time.monotonic()
    shown, shown_s = "", 0.0
    try:
        while not teleop.quit:
            ready, _, _ = select.select([fd], [], [], max(0.0, next_s - time.monotonic()))
            now = time.monotonic()
            if ready:
                for key in os.read(fd, 64).decode(errors="ignore"):
                    teleop.on_key(key, now, mode_pub)
            if now < next_s:
                continue
            next_s = max(next_s + period_s, now)
            twist = teleop.twist(now)
            teleop.publish(twist, twist_pub)
            line = teleop.status_line(twist, status.get())
            if line != shown and now - shown_s >= REDRAW_S:
                print("\r\033[K" + line, end="", file=sys.stderr, flush=True)
                shown, shown_s = line, now
    finally:
        for _ in range(STOP_REPEATS):
            twist_pub.put(Twist.zero())
            time.sleep(0.01)
        time.sleep(0.05)  # let the last samples leave before the session closes
        subscriber.undeclare()


if __name__ == "__main__":
    raise SystemExit(main())
