"""``rollerctl view``: the hand live in a browser, with a control panel.

Usage::

    rollerctl view [--host 127.0.0.1] [--port 8080] [--rate 20] [--radius 0.03] [--no-control]
        [--connect tcp/127.0.0.1:7447] [--prefix rollerctl/hand0]

Serves a web page (viser) at ``http://HOST:PORT`` that draws, from the wire alone
(``state/joints``, ``state/object``, ``sim/object``, ``cmd/twist``, ``cmd/mode``,
``status/*``, ``state/goal``), the hand at the measured joint angles, the estimated and the
true object, the contacts and the twists (:mod:`rollerctl.viewer`), and lists the
configuration and the components' status. The *Goal* folder follows ``rollerctl planner``'s
goal (:class:`GoalProgress`): its state, a progress bar by predicted time, the plan with the
segments done struck through and the running one in bold, what is left. The control panel
publishes ``cmd/mode`` (one button per configuration) and, while *drive* is on, the
sliders' twist on ``cmd/twist`` at :data:`TWIST_RATE_HZ` (the controller's watchdog stops
the object 0.2 s after the last one); *stop* zeroes the sliders, turns drive off and sends
zero twists. Drive turns off by itself when the last browser tab
disconnects. With no browser connected nothing is drawn (the subscriptions stay).

The page binds 127.0.0.1 unless ``--host`` says otherwise (viser's own default is every
interface); anyone who can reach the page can move the hand, so ``--no-control`` serves it
without the panel. The view is a node on Zenoh like the services: liveliness
``{p}/alive/view`` and ``{p}/status/view`` (browser clients, frames drawn, commands sent).

Exit codes: 0 stopped by SIGINT/SIGTERM, 2 invalid arguments or the ``viz`` extra missing.
"""

from __future__ import annotations

import argparse
import contextlib
import ipaddress
import logging
import math
import socket
import sys
import threading
import time
from typing import TYPE_CHECKING

from rollerctl.arguments import Parser
from rollerctl.commands.goto import progress_fraction
from rollerctl.configurations import MODES
from rollerctl.exceptions import MissingOptionalDependency, ValidationError
from rollerctl.messages import (
    GoalFeedback,
    JointState,
    ModeCommand,
    ObjectState,
    Status,
    Twist,
)
from rollerctl.params import NOMINAL_SPHERE
from rollerctl.transport import (
    Keys,
    LatestByKey,
    NetworkPolicyError,
    Node,
    add_zenoh_arguments,
    config_from_args,
)

__all__ = [
    "AXES",
    "COMMAND_FRESH_S",
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "LOOP_PERIOD_S",
    "SLIDER_ANGULAR_RAD_S",
    "SLIDER_LINEAR_MM_S",
    "STALE_S",
    "STOP_REPEATS",
    "TEXT_EVERY_FRAMES",
    "TWIST_RATE_HZ",
    "ControlPanel",
    "GoalProgress",
    "View",
    "build_parser",
    "main",
    "status_markdown",
]

if TYPE_CHECKING:
    import viser

    from rollerctl.transport import MessagePublisher
    from rollerctl.viewer import Drawn, HandScene

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080  # viser's default
TWIST_RATE_HZ = 20.0  # cmd/twist while driving (controller watchdog 0.2 s: 4 periods)
STALE_S = 1.0  # [s] an object state older than this is not drawn
STOP_REPEATS = 3  # zero twists sent by *stop* (one may be lost; the watchdog stops anyway)
SLIDER_LINEAR_MM_S = 20.0  # [mm/s] slider range, each axis
SLIDER_ANGULAR_RAD_S = 1.0  # [rad/s] slider range, each axis
AXES = ("x", "y", "z")
COMMAND_FRESH_S = 0.2  # [s] a cmd/twist older than the controller's watchdog is not drawn
LOOP_PERIOD_S = 0.01  # [s] the loop wakes this often to draw and send when due
TEXT_EVERY_FRAMES = 5  # the status text is refreshed every this many frames

log = logging.getLogger("rollerctl.view")


class ControlPanel:
    """Configuration buttons, twist sliders, drive and stop; publishes on the wire.

    GUI callbacks run on viser's threads; :meth:`tick` runs on the view's loop and sends the
    twist while driving. Sending and switching drive off happen under one lock, so no slider
    twist goes out after *stop*'s zero twists.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        twist_pub: MessagePublisher,
        mode_pub: MessagePublisher,
    ) -> None:
        self._twist_pub = twist_pub
        self._mode_pub = mode_pub
        self._lock = threading.Lock()
        self.twists_sent = 0
        self.modes_sent = 0
        self._next_twist_s = 0.0
        gui = server.gui
        with gui.add_folder("Configuration (Table II)"):
            buttons = gui.add_button_group("mode", MODES)
            buttons.on_click(lambda event: self.send_mode(str(event.target.value)))
        with gui.add_folder("Twist of the object (palm frame G)"):
            self._linear = [
                gui.add_slider(f"v{a} [mm/s]", -SLIDER_LINEAR_MM_S, SLIDER_LINEAR_MM_S, 0.5, 0.0)
                for a in AXES
            ]
            self._angular = [
                gui.add_slider(
                    f"ω{a} [rad/s]", -SLIDER_ANGULAR_RAD_S, SLIDER_ANGULAR_RAD_S, 0.05, 0.0
                )
                for a in AXES
            ]
            self._drive = gui.add_checkbox(
                "drive", False, hint=f"send the sliders' twist at {TWIST_RATE_HZ:g} Hz"
            )
            stop = gui.add_button("stop", color="red", hint="zero twist, drive off")
            stop.on_click(lambda _: self.stop())
        server.on_client_disconnect(lambda _: self._on_disconnect(server))

    @property
    def driving(self) -> bool:
        """Whether the sliders' twist is being sent."""
        return bool(self._drive.value)

    def twist(self) -> Twist:
        """The sliders' twist [m/s, rad/s], validated (raises ValidationError if absurd)."""
        return Twist(
            linear=[1e-3 * float(s.value) for s in self._linear],
            angular=[float(s.value) for s in self._angular],
        )

    def send_mode(self, mode: str) -> None:
        """Publish ``cmd/mode``."""
        command = ModeCommand(mode=mode)
        with self._lock:
            self._mode_pub.put(command)
            self.modes_sent += 1
        log.info("cmd/mode %s sent", mode)

    def stop(self) -> None:
        """Drive off, sliders to zero, zero twists sent (no slider twist can follow them)."""
        with self._lock:
            self._drive.value = False
            for _ in range(STOP_REPEATS):
                self._twist_pub.put(Twist.zero())
                self.twists_sent += 1
        for slider in (*self._linear, *self._angular):
            slider.value = 0.0

    def tick(self, now_s: float) -> None:
        """Send the sliders' twist if driving and due (call from the view's loop)."""
        if not self.driving or now_s < self._next_twist_s:
            return
        try:
            twist = self.twist()
        except ValidationError as error:
            log.warning("twist not sent: %s", error)
            return
        with self._lock:
            if not self.driving:  # stopped meanwhile
                return
            self._next_twist_s = now_s + 1.0 / TWIST_RATE_HZ
            self._twist_pub.put(twist)
            self.twists_sent += 1

    def _on_disconnect(self, server: viser.ViserServer) -> None:
        if not server.get_clients() and self.driving:
            log.info("last browser disconnected: stop")
            self.stop()


class GoalProgress:
    """What the *Goal* folder shows of ``state/goal``: one goal at a time, its history.

    ``state/goal`` carries the latest plan (the running segment first) and how many
    segments have run; the segments that ended are remembered here as the count grows, and
    the bar's total is the first plan's predicted time (as ``rollerctl goto`` shows it).
    """

    def __init__(self) -> None:
        self.id = ""
        self.total_s = 0.0
        self.done: list[str] = []
        self._running = ""
        self._count = 0

    def update(self, fb: GoalFeedback | None) -> tuple[float, str]:
        """The bar's fraction (0–1) and the markdown for the latest feedback."""
        if fb is None:
            return 0.0, "no goal on state/goal yet (`rollerctl goto`, the planner)"
        if fb.id != self.id:
            self.id, self.total_s, self.done, self._running, self._count = fb.id, 0.0, [], "", 0
        if fb.state == "active" and self.total_s == 0.0:
            self.total_s = fb.time_left_s
        if fb.segments_done > self._count and self._running:  # some ended between updates
            self.done += [self._running] + ["…"] * (fb.segments_done - self._count - 1)
        self._count = max(self._count, fb.segments_done)
        self._running = fb.running or self._running
        rest = fb.plan[1:] if fb.running else fb.plan
        plan = [f"~~{s}~~" for s in self.done]
        plan += [f"**{fb.running}**"] if fb.running else []
        plan += list(rest)
        left = (
            f"{math.degrees(fb.remaining_rad):.1f}° and {1e3 * fb.remaining_m:.1f} mm left, "
            f"~{fb.time_left_s:.0f} s"
        )
        lines = [
            f"**goal** `{fb.id}` **{fb.state}**"
            + (f": segment {fb.segments_done + 1}" if fb.running else f", {fb.segments_done} run"),
            "",
            left + (f"  \n{fb.reason}" if fb.reason else ""),
            "",
            "**plan** " + (", ".join(plan) or "—"),
        ]
        return progress_fraction(fb, self.total_s), "\n".join(lines)


class View:
    """The view's subscriptions, scene and panel, and the counters of ``status/view``."""

    def __init__(self, args: argparse.Namespace, keys: Keys) -> None:
        self.args = args
        self.keys = keys
        self.url = ""
        self.frames = 0
        self.server: viser.ViserServer | None = None
        self.panel: ControlPanel | None = None

    def attach(self, node: Node, server: viser.ViserServer, scene: HandScene) -> None:
        """Subscribe, build the page; log where it is served."""
        k = self.keys
        self.server, self.scene = server, scene
        self.joints = node.latest(k.state_joints, JointState)
        self.estimate = node.latest(k.state_object, ObjectState)
        self.truth = node.latest(k.sim_object, ObjectState)
        self.commanded = node.latest(k.cmd_twist, Twist)
        self.mode = node.latest(k.cmd_mode, ModeCommand)
        self.goal = node.latest(k.state_goal, GoalFeedback)
        self.goal_progress = GoalProgress()
        self.statuses: LatestByKey[Status] = LatestByKey(Status, node.rejects)
        node.subscribe(k.status_all, self.statuses)
        if not self.args.no_control:
            self.panel = ControlPanel(
                server, node.publisher(k.cmd_twist), node.publisher(k.cmd_mode)
            )
        with server.gui.add_folder("Goal (state/goal)"):
            self._goal_bar = server.gui.add_progress_bar(0.0, animated=False)
            self._goal_text = server.gui.add_markdown("no goal yet")
        with server.gui.add_folder("Status"):
            self._text = server.gui.add_markdown("starting")
            server.gui.add_markdown(scene.legend())
        port = server.get_port()
        self.url = f"http://{self.args.host}:{port}"
        log.info("view of %s served at %s", k.prefix, self.url)
        if self.args.port not in (0, port):
            log.warning("port %d was taken: serving on %d", self.args.port, port)
        if not _is_loopback(self.args.host):
            log.warning(
                "the page is reachable beyond this machine (--host %s): whoever reaches it "
                "can move the hand%s",
                self.args.host,
                "" if self.args.no_control else " (--no-control serves it without the panel)",
            )

    def draw(self, now_s: float) -> None:
        """Redraw the scene from the latest messages and refresh the status text."""
        estimate = self.estimate.get_fresh(STALE_S, now_s)
        commanded = self.commanded.get_fresh(COMMAND_FRESH_S, now_s)
        drawn = self.scene.update(
            self.joints.get(), estimate, self.truth.get_fresh(STALE_S, now_s), commanded
        )
        self.frames += 1
        if self.frames % TEXT_EVERY_FRAMES == 1:
            self._text.content = status_markdown(
                self.keys,
                drawn,
                self.statuses.snapshot(),
                self.mode.get(),
                commanded,
                estimate,
                now_s,
            )
            fraction, text = self.goal_progress.update(self.goal.get())
            self._goal_bar.value = 100.0 * fraction
            self._goal_text.content = text

    def run(self, node: Node) -> None:
        """Redraw at ``--rate`` while a browser watches, drive the panel, until SIGTERM."""
        draw_period_s = 1.0 / self.args.rate
        next_draw_s = time.monotonic()
        while not node.stop.is_set():
            now_s = time.monotonic()
            if now_s >= next_draw_s and self._watched():
                self.draw(now_s)
                next_draw_s = max(next_draw_s + draw_period_s, now_s)
            if self.panel is not None:
                self.panel.tick(now_s)
            node.stop.wait(LOOP_PERIOD_S)
        if self.panel is not None and self.panel.driving:
            self.panel.stop()

    def _watched(self) -> bool:
        """Whether a browser is connected (nobody watching: nothing is drawn)."""
        return self.server is not None and bool(self.server.get_clients())

    def status(self) -> Status:
        """``status/view``: where it is served, browser clients, frames, commands sent."""
        clients = 0 if self.server is None else len(self.server.get_clients())
        counters: dict[str, float] = {"clients": float(clients), "frames": float(self.frames)}
        if self.panel is not None:
            counters["twists_sent"] = float(self.panel.twists_sent)
            counters["modes_sent"] = float(self.panel.modes_sent)
        detail = self.url or "starting"
        if self.panel is not None and self.panel.driving:
            detail += "; driving"
        return Status(component="view", state="ok", detail=detail, counters=counters)


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _fmt(values: list[float] | None, scale: float = 1.0, digits: int = 1) -> str:
    if values is None:
        return "—"
    return " ".join(f"{scale * v:+.{digits}f}" for v in values)


def status_markdown(
    keys: Keys,
    drawn: Drawn,
    statuses: dict[str, tuple[Status, float]],
    mode: ModeCommand | None,
    commanded: Twist | None,
    estimate: ObjectState | None,
    now_s: float,
) -> str:
    """The status panel's text: configuration, components, twists, contacts."""
    lines = [
        f"**prefix** `{keys.prefix}`  ",
        f"**last cmd/mode** {mode.mode if mode else '—'}",
        "",
        "| component | state | detail | age |",
        "| --- | --- | --- | --- |",
    ]
    for key, (status, t) in sorted(statuses.items()):
        lines.append(
            f"| {Keys.component_of(key)} | {status.state} | {status.detail} | {now_s - t:.1f} s |"
        )
    if not statuses:
        lines.append("| — | | nothing on status/* yet | |")
    v_est = estimate.linear if estimate else None
    w_est = estimate.angular if estimate else None
    gaps = ", ".join(f"{i}: {1e3 * c.gap_m:+.1f} mm" for i, c in sorted(drawn.contacts.items()))
    lines += [
        "",
        f"**cmd/twist** v [{_fmt(commanded.linear if commanded else None, 1e3)}] mm/s, "
        f"ω [{_fmt(commanded.angular if commanded else None, 1.0, 2)}] rad/s  ",
        f"**estimate** v [{_fmt(v_est, 1e3)}] mm/s, ω [{_fmt(w_est, 1.0, 2)}] rad/s  ",
        f"**object** [{_fmt(None if drawn.estimate_G is None else list(drawn.estimate_G), 1e3)}]"
        " mm  ",
        f"**contacts** (gap) {gaps or '—'}",
    ]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    parser = Parser(
        prog="rollerctl view",
        description="The hand live in a browser (viser), with a control panel.",
    )
    parser.add_argument(
        "--host",
        default=DEFAULT_HOST,
        help=f"address the web page binds (default {DEFAULT_HOST}; 0.0.0.0 exposes it)",
    )
    parser.add_argument(
        "--port", type=int, default=DEFAULT_PORT, help=f"web page port (default {DEFAULT_PORT})"
    )
    parser.add_argument("--rate", type=float, default=20.0, help="redraw rate [Hz] (default 20)")
    parser.add_argument(
        "--radius",
        type=float,
        default=NOMINAL_SPHERE.radius,
        help=f"object sphere radius R [m], as given to the controller "
        f"(default {NOMINAL_SPHERE.radius:g})",
    )
    parser.add_argument(
        "--no-control", action="store_true", help="serve the view without the control panel"
    )
    parser.add_argument("--log-level", default="info", help="logging level (default info)")
    return add_zenoh_arguments(parser)


def _check(args: argparse.Namespace) -> None:
    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port must be in [0, 65535], got {args.port}")
    if not (math.isfinite(args.rate) and 1.0 <= args.rate <= 60.0):
        raise ValueError(f"--rate must be in [1, 60] Hz, got {args.rate:g}")
    if not (math.isfinite(args.radius) and 0.005 <= args.radius <= 0.2):
        raise ValueError(f"--radius must be in [0.005, 0.2] m, got {args.radius:g}")
    _check_bindable(args.host)


def _check_bindable(host: str) -> None:
    """Raise ValueError unless a TCP socket can bind ``host`` (viser would retry forever)."""
    try:
        infos = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)
        with socket.socket(infos[0][0], socket.SOCK_STREAM) as probe:
            probe.bind(infos[0][4])
    except OSError as error:
        raise ValueError(f"cannot serve on --host {host!r}: {error}") from None


def _error(text: str) -> int:
    print(f"rollerctl view: error: {text}", file=sys.stderr)
    return 2


def _handshake_in_one_line(record: logging.LogRecord) -> bool:
    """Log filter: a failed websocket handshake as one warning line, without its traceback."""
    if record.getMessage() == "opening handshake failed" and record.exc_info:
        record.msg = f"opening handshake failed: {record.exc_info[1]}"
        record.args, record.exc_info, record.exc_text = (), None, None
        record.levelno, record.levelname = logging.WARNING, "WARNING"
    return True


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rollerctl view``."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=getattr(logging, str(args.log_level).upper(), logging.INFO),
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    logging.getLogger("websockets").setLevel(logging.WARNING)
    # A browser that opens a connection and closes it before the handshake (a preconnect)
    # is logged by websockets as an error with a 20-line traceback: one line instead.
    logging.getLogger("websockets.server").addFilter(_handshake_in_one_line)
    try:
        _check(args)
        config = config_from_args(args)
        keys = Keys(args.prefix)
    except (ValidationError, NetworkPolicyError, ValueError) as error:
        return _error(str(error))
    try:
        import viser

        from rollerctl.viewer import HandScene
    except ImportError as error:  # one line, exit 1, like every missing extra (rollerctl.cli)
        raise MissingOptionalDependency(
            f"needs {error.name}, from the 'viz' extra: pip install 'rollerctl[viz]'"
        ) from None
    from rollerctl.model import HandModel

    view = View(args, keys)
    with Node("view", config, keys.prefix, status_provider=view.status) as node:
        with contextlib.redirect_stdout(sys.stderr):  # viser's banner: stdout is for results
            server = viser.ViserServer(host=args.host, port=args.port, verbose=False)
        try:
            view.attach(node, server, HandScene(server, HandModel(), args.radius))
            view.run(node)
        finally:
            with contextlib.redirect_stdout(sys.stderr):
                server.stop()
    return 0
