"""``rollerctl monitor``: live table of joints, object state and component status.

Usage::

    rollerctl monitor [--once] [--wait 1.5] [--rate 4] [--connect tcp/127.0.0.1:PORT]

Subscribes to ``state/joints``, ``cmd/joints``, ``state/object``, ``sim/object``,
``state/object_measured``, ``cmd/twist``, ``cmd/mode``, ``status/*`` and the liveliness
tokens ``alive/*`` under the prefix. ``--once`` collects for ``--wait`` seconds, prints one
snapshot and exits 0, or 1 if nothing is alive under the prefix (scriptable, testable);
otherwise a rich live view refreshes at ``--rate`` Hz until Ctrl-C. Invalid payloads are
counted and shown, never fatal.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import threading
import time
from typing import Any

import zenoh
from rich.console import Console, Group
from rich.live import Live
from rich.markup import escape
from rich.table import Table

from rollerctl.arguments import Parser, positive_float
from rollerctl.exceptions import UsageError, ValidationError
from rollerctl.messages import (
    JointCommand,
    JointState,
    ModeCommand,
    ObjectState,
    RejectCounter,
    Status,
    Twist,
)
from rollerctl.params import JOINT_NAMES
from rollerctl.transport import (
    Keys,
    Latest,
    LatestByKey,
    add_zenoh_arguments,
    config_from_args,
    open_session,
)

__all__ = ["Snapshot", "build_parser", "main"]

_STATE_STYLE = {"ok": "green", "degraded": "yellow", "fault": "bold red"}


class Snapshot:
    """Everything the monitor subscribes to, with the latest value of each."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.keys = keys
        self.rejects = RejectCounter()
        self.joints: Latest[JointState] = Latest(JointState, self.rejects)
        self.commands: Latest[JointCommand] = Latest(JointCommand, self.rejects)
        self.twist: Latest[Twist] = Latest(Twist, self.rejects)
        self.mode: Latest[ModeCommand] = Latest(ModeCommand, self.rejects)
        self.objects: LatestByKey[ObjectState] = LatestByKey(ObjectState, self.rejects)
        self.statuses: LatestByKey[Status] = LatestByKey(Status, self.rejects)
        self._alive: set[str] = set()
        self._lock = threading.Lock()
        self._subs = [
            session.declare_subscriber(keys.state_joints, self.joints),
            session.declare_subscriber(keys.cmd_joints, self.commands),
            session.declare_subscriber(keys.cmd_twist, self.twist),
            session.declare_subscriber(keys.cmd_mode, self.mode),
            session.declare_subscriber(keys.state_object, self.objects),
            session.declare_subscriber(keys.sim_object, self.objects),
            session.declare_subscriber(keys.state_object_measured, self.objects),
            session.declare_subscriber(keys.status_all, self.statuses),
            session.liveliness().declare_subscriber(keys.alive_all, self._on_token, history=True),
        ]

    def _on_token(self, sample: zenoh.Sample) -> None:
        name = Keys.component_of(sample.key_expr)
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(name)
            else:
                self._alive.discard(name)

    def alive(self) -> set[str]:
        """Components whose liveliness token is present."""
        with self._lock:
            return set(self._alive)

    def render(self) -> Group:
        """The current view as rich renderables."""
        now = time.monotonic()
        return Group(
            self._joint_table(now),
            self._object_table(now),
            self._status_table(now),
            self._footer(now),
        )

    def _joint_table(self, now: float) -> Table:
        state, t_state = self.joints.get_with_time()
        cmd, t_cmd = self.commands.get_with_time()
        table = Table(
            title=f"joints  state {_age(state, t_state, now)}  command {_age(cmd, t_cmd, now)}",
            title_justify="left",
        )
        for column in ("joint", "q [deg]", "q̇ [rad/s]", "effort", "cmd q [deg]", "cmd q̇ [rad/s]"):
            table.add_column(
                escape(column), justify="left" if column == "joint" else "right", no_wrap=True
            )
        measured = state.as_dict() if state else {}
        commanded = cmd.as_dict() if cmd else {}
        for name in JOINT_NAMES:
            m = measured.get(name)
            c = commanded.get(name)
            table.add_row(
                name,
                _f(math.degrees(m[0]) if m else None, 1),
                _f(m[1] if m else None, 2),
                _f(m[2] if m else None, 2),
                _f(math.degrees(c[0]) if c else None, 1),
                _f(c[1] if c else None, 2),
            )
        return table

    def _object_table(self, now: float) -> Table:
        table = Table(title="object (palm frame G)", title_justify="left")
        for column in (
            "key",
            "source",
            "position [mm]",
            "quat xyzw",
            "v [mm/s]",
            "ω [rad/s]",
            "age",
        ):
            table.add_column(escape(column), no_wrap=True)
        for key, (obj, t) in sorted(self.objects.snapshot().items()):
            table.add_row(
                escape(key.removeprefix(self.keys.prefix + "/")),
                escape(obj.source),
                _vec([1000.0 * x for x in obj.position], 1),
                _vec(obj.orientation, 3),
                _vec([1000.0 * x for x in obj.linear], 1),
                _vec(obj.angular, 2),
                f"{now - t:.2f} s",
            )
        if table.row_count == 0:
            table.add_row("—", "no object state yet", "", "", "", "", "")
        return table

    def _status_table(self, now: float) -> Table:
        table = Table(title="components", title_justify="left")
        for column in ("component", "alive", "state", "detail", "counters", "age"):
            table.add_column(escape(column), no_wrap=column != "counters")
        statuses = {Keys.component_of(k): v for k, v in self.statuses.snapshot().items()}
        alive = self.alive()
        for name in sorted(alive | set(statuses)):
            status, t = statuses.get(name, (None, 0.0))
            state = status.state if status else "—"
            counters = (
                ", ".join(f"{k}={_num(v)}" for k, v in sorted(status.counters.items()))
                if status
                else ""
            )
            table.add_row(
                escape(name),
                "yes" if name in alive else "no",
                f"[{_STATE_STYLE.get(state, '')}]{state}[/]" if status else state,
                escape(status.detail) if status else "",
                escape(counters),
                f"{now - t:.2f} s" if status else "",
            )
        if table.row_count == 0:
            table.add_row("—", "", "", "nothing alive under " + self.keys.prefix, "", "")
        return table

    def _footer(self, now: float) -> str:
        twist, t_twist = self.twist.get_with_time()
        mode = self.mode.get()
        parts = [f"mode: {mode.mode if mode else '—'}"]
        if twist:
            parts.append(
                f"cmd/twist: v {_vec(twist.linear, 3)} m/s ω {_vec(twist.angular, 3)} rad/s "
                f"({now - t_twist:.2f} s ago)"
            )
        else:
            parts.append("cmd/twist: —")
        rejects = self.rejects.counts()
        if rejects:
            parts.append("rejected: " + ", ".join(f"{k}={v}" for k, v in sorted(rejects.items())))
        return escape("   ".join(parts))

    def close(self) -> None:
        """Undeclare every subscriber."""
        for sub in self._subs:
            sub.undeclare()


def _f(value: float | None, digits: int) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def _num(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else f"{value:.3g}"


def _vec(values: list[float], digits: int) -> str:
    return " ".join(f"{v:+.{digits}f}" for v in values)


def _age(msg: Any, t: float, now: float) -> str:
    return "—" if msg is None else f"{now - t:.2f} s ago"


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    parser = Parser(
        prog="rollerctl monitor", description="Live table of joints, object and status."
    )
    parser.add_argument("--once", action="store_true", help="print one snapshot and exit")
    parser.add_argument(
        "--wait",
        type=positive_float,
        default=1.5,
        metavar="S",
        help="with --once: seconds to collect before printing (default 1.5)",
    )
    parser.add_argument(
        "--rate",
        type=positive_float,
        default=4.0,
        help="refresh rate [Hz] (default 4)",
    )
    return add_zenoh_arguments(parser)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rollerctl monitor``."""
    args = build_parser().parse_args(argv)
    try:
        keys = Keys(args.prefix)
        config = config_from_args(args)
    except (UsageError, ValidationError, ValueError) as error:
        print(f"rollerctl monitor: error: {error}", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    console = Console() if sys.stdout.isatty() else Console(width=140, no_color=True)
    with open_session(config) as session:
        snapshot = Snapshot(session, keys)
        try:
            if args.once:
                time.sleep(max(0.0, args.wait))
                console.print(snapshot.render())
                return 0 if snapshot.alive() else 1
            period_s = 1.0 / max(0.5, min(args.rate, 30.0))
            try:
                with Live(snapshot.render(), console=console, auto_refresh=False) as live:
                    while True:
                        time.sleep(period_s)
                        live.update(snapshot.render(), refresh=True)
            except KeyboardInterrupt:
                return 0
        finally:
            snapshot.close()


if __name__ == "__main__":
    raise SystemExit(main())
