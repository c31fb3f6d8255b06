"""``rollerctl demo``: sim + controller as processes, a scripted manipulation, what it achieved.

Starts ``rollerctl sim`` (listening on a free loopback port) and ``rollerctl controller``
(connected to it) as separate OS processes, waits for their liveliness tokens, then runs a
script: first, with ``--goals`` (the default), orientation goals sent to ``rollerctl planner``
(a third process) while the hand holds the ball in VVV
(:mod:`rollerctl.commands.demo_goals`), then twists through every configuration of Table II.
The controller runs on its odometry alone;
the sim's ground truth (``sim/object``) only measures. For each segment the table gives the
commanded and achieved twist component, the error, the drift of the ball's centre off the
commanded motion, and whether the grasp held. Plots of commanded vs achieved twist and a
contact sheet of the hand in each configuration go to ``--out``, with the goals' table and
plot. Exit status 1 if the grasp was lost, the controller reported a fault during a segment
or a goal did not pass, 2 if the processes did not come up.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from rollerctl.arguments import Parser, output_dir, positive_float
from rollerctl.commands.demo_goals import render_goals_table, run_goals, write_goals_plot
from rollerctl.commands.grasp import follow
from rollerctl.controller_status import parse
from rollerctl.exceptions import MissingOptionalDependency
from rollerctl.messages import (
    GraspCommand,
    GraspState,
    JointState,
    ModeCommand,
    ObjectState,
    Status,
    Twist,
)
from rollerctl.transport import (
    Keys,
    Latest,
    MessagePublisher,
    NotAliveError,
    make_config,
    open_session,
    subscribe_latest,
    wait_alive,
)
from rollerctl.transport import free_loopback_port as free_port  # for the tests, too

__all__ = [
    "AXIS_NAMES",
    "DY_M",
    "DZ_M",
    "SCRIPT",
    "V_M_S",
    "W_RAD_S",
    "Processes",
    "Result",
    "Segment",
    "angular_rate",
    "fig5_summary",
    "free_port",
    "main",
    "measure",
    "render_table",
    "rotation_of",
    "run_script",
    "write_plots",
]

AXIS_NAMES = ("TX", "TY", "TZ", "RX", "RY", "RZ")


@dataclass(frozen=True)
class Segment:
    """One scripted step: a configuration and a constant twist for a duration."""

    mode: str
    label: str
    twist_G: tuple[float, float, float, float, float, float]  # [m/s]*3, [rad/s]*3
    duration_s: float
    measured: bool = True
    #: Stop when the controller's estimate has moved this far along the axis [m] (within
    #: twice the duration), instead of after the duration.
    distance_m: float | None = None


def _seg(mode: str, label: str, axis: str, value: float, duration_s: float) -> Segment:
    twist = [0.0] * 6
    twist[AXIS_NAMES.index(axis)] = value
    return Segment(mode, label, tuple(twist), duration_s)  # type: ignore[arg-type]


def _leg(label: str, axis: str, value: float, distance_m: float) -> Segment:
    """A VVH leg of the Fig. 5 circuit: ``distance_m`` along ``axis`` on the estimate."""
    seg = _seg("VVH", label, axis, value, distance_m / abs(value))
    return Segment(seg.mode, label, seg.twist_G, seg.duration_s, distance_m=distance_m)


V_M_S = 0.01  # [m/s] translation speed of the script
W_RAD_S = 0.5  # [rad/s] rotation speed of the script
DY_M = 0.006  # [m] Fig. 5 circuit: Y step
DZ_M = 0.006  # [m] Fig. 5 circuit: Z step

SCRIPT: tuple[Segment, ...] = (
    _seg("VVV", "VVV R_Z", "RZ", W_RAD_S, 4.0),
    _seg("VVV", "VVV T_Y +", "TY", V_M_S, 1.0),
    _seg("VVV", "VVV T_Y -", "TY", -V_M_S, 1.0),
    _seg("HHx", "HHx T_X +", "TX", V_M_S, 1.0),
    _seg("HHx", "HHx T_X -", "TX", -V_M_S, 1.0),
    _seg("HHx", "HHx T_Z +", "TZ", V_M_S, 1.0),
    _seg("HHx", "HHx T_Z -", "TZ", -V_M_S, 1.0),
    _seg("HHx", "HHx R_Y", "RY", W_RAD_S, 2.0),
    # From H, the synchronised pivots turn toward V: R_X about −X (the pivots' range).
    _seg("PPx", "PPx R_X", "RX", -W_RAD_S, 1.5),
    # VVH: the switch leaves the ball off the X axis toward finger 3 (VVH's nominal 6 mm),
    # then the Fig. 5 circuit.
    # The legs end on the controller's estimate (a leg run by time came out short or long
    # when the machine stalled the processes, and the circuit's radii with it).
    _leg("Fig.5 +dy", "TY", V_M_S, DY_M),
    _leg("Fig.5 +dz", "TZ", V_M_S, DZ_M),
    _leg("Fig.5 -dy", "TY", -V_M_S, DY_M),
    _leg("Fig.5 -dz", "TZ", -V_M_S, DZ_M),
    _seg("HHH", "HHH T_Z +", "TZ", V_M_S, 1.0),
    _seg("HHH", "HHH T_Z -", "TZ", -V_M_S, 1.0),
)


@dataclass
class Result:
    """What one segment achieved, measured on the sim's ground truth."""

    label: str
    mode: str
    axis: str
    commanded: float
    achieved: float
    error_pct: float
    drift_mm: float
    held: bool
    samples: int = 0
    series: dict[str, list[float]] = field(default_factory=dict, repr=False)
    first: ObjectState | None = field(default=None, repr=False)
    last: ObjectState | None = field(default=None, repr=False)
    mean_position_G: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: The worst controller status seen during the segment ("ok", or "fault: …").
    controller: str = "ok"


def rotation_of(obj: ObjectState) -> np.ndarray:
    """Rotation matrix (in G) of an object state's x-y-z-w quaternion."""
    x, y, z, w = obj.orientation
    return pin.Quaternion(w, x, y, z).normalized().matrix()


def angular_rate(first: ObjectState, last: ObjectState, duration_s: float) -> np.ndarray:
    """Average angular velocity [rad/s] in G between two object states."""
    return pin.log3(rotation_of(last) @ rotation_of(first).T) / duration_s


def measure(segment: Segment, samples: list[tuple[float, ObjectState]], start_G) -> Result:
    """Achieved twist along the commanded axis (ground truth), drift, grasp held."""
    k = int(np.argmax(np.abs(segment.twist_G)))
    axis, commanded = AXIS_NAMES[k], segment.twist_G[k]
    (t0, first), (t1, last) = samples[0], samples[-1]
    dt = max(t1 - t0, 1e-6)
    p0, p1 = np.array(first.position), np.array(last.position)
    if k < 3:
        velocity = (p1 - p0) / dt
        achieved = float(velocity[k])
        off = (p1 - p0).copy()
        off[k] = 0.0
        drift = float(np.linalg.norm(off))
    else:
        rot = angular_rate(first, last, dt)
        achieved = float(rot[k - 3])
        drift = float(np.linalg.norm(p1 - p0))
    error = 100.0 * (achieved - commanded) / commanded
    held = bool(np.linalg.norm(p1 - np.asarray(start_G)) < 0.03 and p1[2] > 0.05)
    series = {
        "t": [t - t0 for t, _ in samples],
        "achieved": [(o.linear[k] if k < 3 else o.angular[k - 3]) for _, o in samples],
    }
    mean = np.mean([o.position for _, o in samples], axis=0)
    return Result(
        segment.label,
        segment.mode,
        axis,
        commanded,
        achieved,
        error,
        1e3 * drift,
        held,
        len(samples),
        series,
        first,
        last,
        (float(mean[0]), float(mean[1]), float(mean[2])),
    )


def fig5_summary(results: list[Result], radius_m: float, roller_radius_m: float) -> dict:
    """The Fig. 5 circuit measured on ground truth: centre return and net R_X vs the paper.

    The effective radius of the R_X rolling on the vertical rollers of fingers 1 and 2 is the
    distance of their contacts from the X axis through the centre: R·|y_D|/(r + R) for the
    centre at y_D from the rollers' plane (y = 0), averaged over each T_Z step.
    """
    by = {r.label: r for r in results}
    steps = [by.get(k) for k in ("Fig.5 +dy", "Fig.5 +dz", "Fig.5 -dy", "Fig.5 -dz")]
    if any(s is None or s.first is None or s.last is None for s in steps):
        return {}
    up, down = steps[1], steps[3]
    r1 = radius_m * abs(up.mean_position_G[1]) / (radius_m + roller_radius_m)
    r2 = radius_m * abs(down.mean_position_G[1]) / (radius_m + roller_radius_m)
    dz = float(up.last.position[2] - up.first.position[2])
    net = angular_rate(steps[0].first, steps[3].last, 1.0)
    back = np.subtract(steps[3].last.position, steps[0].first.position)
    return {
        "R1_mm": 1e3 * r1,
        "R2_mm": 1e3 * r2,
        "dz_mm": 1e3 * dz,
        "net_rx_rad": float(net[0]),
        "predicted_rx_rad": dz * (1.0 / r1 - 1.0 / r2),
        "centre_return_mm": float(1e3 * np.linalg.norm(back)),
    }


class Processes:
    """The sim and controller processes of the demo, stopped with SIGTERM on exit."""

    def __init__(
        self,
        port: int,
        out: Path,
        speed: float = 1.0,
        extra: list[str] | None = None,
        mode: str = "VVV",
        prefix: str = "rollerctl/demo",
        record: bool = False,
        radius_m: float | None = None,
        start: str = "grasp",
        sim_extra: list[str] | None = None,
        planner: bool = False,
    ) -> None:
        """Commands for the sim and controller (the recorder, the planner) on one loopback port.

        Args:
            port: the sim listens on ``tcp/127.0.0.1:port``, the others connect to it.
            out: the processes' logs (and the recording) go here.
            speed: the sim's real-time factor.
            extra: further controller arguments.
            mode: the configuration both start in.
            prefix: the key prefix of the hand.
            record: also run ``rollerctl record`` into ``out/run.mcap``.
            radius_m: the sphere's radius for sim and controller (default: nominal).
            start: "grasp" (both start in ``mode``'s grasp) or "open" (the hand open, the
                ball on its stand: ``rollerctl grasp`` takes it).
            sim_extra: further sim arguments (``--object-on-table X Y``).
            planner: also run ``rollerctl planner`` (goals on ``cmd/goal``).
        """
        self.port = port
        self.out = out
        self.procs: dict[str, subprocess.Popen] = {}
        endpoint = f"tcp/127.0.0.1:{port}"
        py = [sys.executable, "-m", "rollerctl.cli"]
        common = ["--mode", mode, "--prefix", prefix]
        if radius_m is not None:
            common += ["--radius", str(radius_m)]
        if start != "grasp":
            common += ["--start", start]
        self.commands = {
            "sim": [
                *py,
                "sim",
                "--listen",
                endpoint,
                "--speed",
                str(speed),
                *common,
                *(sim_extra or []),
            ],
            "controller": [
                *py,
                "controller",
                *("--connect", endpoint, "--wait-connect"),  # the sim listens once settled
                *common,
                *(extra or []),
            ],
        }
        if planner:
            self.commands["planner"] = [
                *py, "planner", "--connect", endpoint, "--wait-connect", "--prefix", prefix,
                *([] if radius_m is None else ["--radius", str(radius_m)]),
            ]  # fmt: skip
        if record:  # every key as ROS 2 messages (docs/ros2.md); SIGTERM finishes the file
            self.commands["record"] = [
                *py, "record", "--out", str(out / "run.mcap"), "--connect", endpoint,
                "--prefix", prefix,
            ]  # fmt: skip

    def __enter__(self) -> Processes:
        self.out.mkdir(parents=True, exist_ok=True)
        for name, cmd in self.commands.items():
            log = open(self.out / f"{name}.log", "w")
            self.procs[name] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
            if name == "sim":
                time.sleep(0.5)  # the controller connects to the sim's listener
        return self

    def __exit__(self, *exc: object) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for name, proc in self.procs.items():
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                print(f"  {name} did not stop on SIGTERM in 5 s: killed", file=sys.stderr)
                proc.kill()

    def dead(self) -> list[str]:
        """Processes that exited."""
        return [n for n, p in self.procs.items() if p.poll() is not None]


def _progress(text: str) -> None:
    print(f"  {text}", flush=True)


def run_script(args: argparse.Namespace, out: Path) -> tuple[list[Result], dict]:
    """Start the processes, run :data:`SCRIPT`, return the results and snapshots."""
    port = free_port()
    keys = Keys(args.prefix)
    extra = ["--rate", str(args.rate)]
    snapshots: dict[str, tuple[dict[str, float], ObjectState]] = {}
    lifecycle: dict[str, str] = {}
    goals = []
    components = ["sim", "controller", *(["planner"] if args.goals else [])]
    with Processes(
        port, out, args.speed, extra, prefix=args.prefix, record=args.record, start="open",
        planner=args.goals,
    ) as procs:  # fmt: skip
        config = make_config(connect=[f"tcp/127.0.0.1:{port}"])
        with open_session(config) as session:
            _progress(f"{', '.join(components)} starting on tcp/127.0.0.1:{port} ...")
            try:
                wait_alive(session, keys, components, timeout_s=args.startup_timeout)
            except NotAliveError as error:
                raise SystemExit(f"demo: {error}; see {out}/*.log") from error
            truth, _s1 = subscribe_latest(session, keys.sim_object, ObjectState)
            joints, _s2 = subscribe_latest(session, keys.state_joints, JointState)
            status, _s3 = subscribe_latest(session, keys.status("controller"), Status)
            estimate, _s4 = subscribe_latest(session, keys.state_object, ObjectState)
            twist_pub = MessagePublisher(session, keys.cmd_twist)
            mode_pub = MessagePublisher(session, keys.cmd_mode)
            twist_pub.wait_matching(5.0)
            mode_pub.wait_matching(5.0)
            if truth.wait(10.0) is None:
                raise SystemExit("demo: no sim/object from the sim")
            grasp = Latest(GraspState, source=keys.state_grasp)
            _s5 = session.declare_subscriber(keys.state_grasp, grasp)
            grasp_pub = MessagePublisher(session, keys.cmd_grasp)
            grasp_pub.wait_matching(5.0)
            time.sleep(0.5)
            stand_G = np.array(truth.get().position)
            _capture(snapshots, "open", joints.get(), truth.get(), (stand_G, 0.0))
            _progress("grasp: the hand closes on the ball on its stand ...")
            held, lifecycle["grasp"] = follow(grasp_pub, GraspCommand(action="close"), grasp, 10.0)
            _progress(lifecycle["grasp"])
            if not held:
                raise SystemExit(f"demo: the hand did not take the ball: {lifecycle['grasp']}")
            time.sleep(0.5)  # the controller settles on the found grasp
            start_G = np.array(truth.get().position)
            taken = estimate.wait(5.0)
            if args.goals:
                _progress("goals: the planner turns the ball (cmd/goal) ...")
                goals = run_goals(session, keys, truth, _progress)
                now = status.get()
                parsed = parse(now) if now is not None else None
                if parsed is not None and parsed.goal != "VVV":  # a goal ended elsewhere
                    _progress(f"configuration {parsed.goal} -> VVV")
                    mode_pub.put(ModeCommand(mode="VVV"))
                    _hold(twist_pub, args.transition_s)
            results: list[Result] = []
            mode = "VVV"
            for n, seg in enumerate(SCRIPT, 1):
                if procs.dead():
                    raise SystemExit(f"demo: {procs.dead()} exited; see {out}/*.log")
                if seg.mode != mode:
                    _progress(f"[{n}/{len(SCRIPT)}] configuration {mode} -> {seg.mode}")
                    _capture(snapshots, mode, joints.get(), truth.get())
                    mode_pub.put(ModeCommand(mode=seg.mode))
                    mode = seg.mode
                    _hold(twist_pub, args.transition_s)
                _progress(f"[{n}/{len(SCRIPT)}] {seg.label} for {seg.duration_s:.2f} s")
                samples, worst = _drive(twist_pub, truth, status, seg, estimate)
                results.append(measure(seg, samples, start_G))
                results[-1].controller = worst
                _hold(twist_pub, 0.3)
            _capture(snapshots, mode, joints.get(), truth.get())
            last_status = status.get()
            if mode != "VVV":  # the ball back over its stand before it is let go
                _progress(f"configuration {mode} -> VVV")
                mode_pub.put(ModeCommand(mode="VVV"))
                _hold(twist_pub, args.transition_s)
            _hold(twist_pub, 0.5)
            if taken is not None:  # back over the stand along VVV's T_Y, on the estimate
                _return_along_y(twist_pub, estimate, taken.position[1])
            held_G = np.array(truth.get().position) - stand_G
            _progress(
                f"release: the hand lets go of the ball, {1e3 * np.linalg.norm(held_G[:2]):.1f} mm "
                f"beside and {1e3 * held_G[2]:+.1f} mm above where it was taken ..."
            )
            _, released = follow(grasp_pub, GraspCommand(action="release"), grasp, 10.0)
            time.sleep(0.5)
            rest = np.array(truth.get().position)
            on_stand = np.linalg.norm(rest - stand_G) < 0.005
            lifecycle["release"] = (
                f"{released}; the ball {'on its stand' if on_stand else 'NOT on its stand'}, "
                f"{1e3 * np.linalg.norm(rest - stand_G):.1f} mm from where it was taken"
            )
            _progress(lifecycle["release"])
            _capture(snapshots, "released", joints.get(), truth.get(), (stand_G, 0.0))
    return results, {
        "snapshots": snapshots, "status": last_status, "lifecycle": lifecycle, "goals": goals,
    }  # fmt: skip


def _return_along_y(
    pub: MessagePublisher, estimate, y_m: float, speed_m_s: float = 0.005, timeout_s: float = 4.0
) -> None:
    """VVV T_Y until the estimated centre is back at ``y_m`` (within 0.3 mm), then rest."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        est = estimate.get()
        if est is None or abs(est.position[1] - y_m) < 3e-4:
            break
        step = -speed_m_s if est.position[1] > y_m else speed_m_s
        pub.put(Twist(linear=[0.0, step, 0.0], angular=[0.0, 0.0, 0.0]))
        time.sleep(0.02)
    _hold(pub, 0.3)


def _hold(pub: MessagePublisher, duration_s: float) -> None:
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        pub.put(Twist.zero())
        time.sleep(0.02)


_SEVERITY = {"ok": 0, "degraded": 1, "fault": 2}


def _drive(
    pub: MessagePublisher, truth, status, seg: Segment, estimate
) -> tuple[list[tuple[float, ObjectState]], str]:
    """Command the segment's twist; the ground-truth samples and the worst status seen."""
    samples: list[tuple[float, ObjectState]] = []
    worst: Status | None = None
    lin, ang = list(seg.twist_G[:3]), list(seg.twist_G[3:])
    k = int(np.argmax(np.abs(seg.twist_G)))
    start = estimate.get()
    if seg.distance_m is not None and start is not None:
        end = time.monotonic() + 2.0 * seg.duration_s
    else:
        start, end = None, time.monotonic() + seg.duration_s
    while (now := time.monotonic()) < end:
        if start is not None and (est := estimate.get()) is not None:
            if abs(est.position[k] - start.position[k]) >= seg.distance_m:
                break
        pub.put(Twist(linear=lin, angular=ang))
        obj = truth.get()
        if obj is not None:
            samples.append((now, obj))
        st = status.get()
        if st is not None and (worst is None or _SEVERITY[st.state] > _SEVERITY[worst.state]):
            worst = st
        time.sleep(0.02)
    obj = truth.get()
    if obj is not None:
        samples.append((time.monotonic(), obj))
    if worst is None or worst.state == "ok":
        return samples, "ok"
    return samples, f"{worst.state}: {worst.detail}"


def _capture(
    snapshots, mode, joints: JointState | None, obj: ObjectState | None, stand=None
) -> None:
    """The picture of ``mode``: joints, object and (None, or where and how low) the stand."""
    if joints is not None and obj is not None:
        snapshots[mode] = (dict(zip(joints.name, joints.position, strict=True)), obj, stand)


def render_table(results: list[Result]) -> str:
    """The demo's table: commanded, achieved, error, drift, held."""
    head = (
        f"{'segment':<12} {'axis':<4} {'commanded':>12} {'achieved':>12} "
        f"{'error':>8} {'drift':>9} {'held':>5}"
    )
    lines = [head, "-" * len(head)]
    for r in results:
        linear = r.axis.startswith("T")
        scale, unit = (1e3, "mm/s") if linear else (1.0, "rad/s")
        lines.append(
            f"{r.label:<12} {r.axis:<4} {r.commanded * scale:>7.3f} {unit:<5}"
            f"{r.achieved * scale:>7.3f} {unit:<5}{r.error_pct:>7.1f}% {r.drift_mm:>6.2f} mm "
            f"{'yes' if r.held else 'NO':>5}"
            + ("" if r.controller == "ok" else f"  controller {r.controller}")
        )
    return "\n".join(lines)


def write_plots(results: list[Result], snapshots: dict, out: Path) -> list[Path]:
    """Commanded vs achieved twist per segment, and the contact sheet of configurations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt

    from rollerctl.sim.snapshot import render_png

    written = []
    n = len(results)
    cols = 4
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 2.6 * rows), squeeze=False)
    for ax, r in zip(axes.ravel(), results, strict=False):
        ax.plot(r.series["t"], r.series["achieved"], label="achieved (ground truth)")
        ax.axhline(r.commanded, color="k", ls="--", label="commanded")
        ax.set_title(f"{r.label} ({r.axis})", fontsize=9)
        ax.set_xlabel("t [s]", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    path = out / "twist_tracking.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    written.append(path)
    if snapshots:
        rows = (len(snapshots) + 3) // 4
        fig, axes = plt.subplots(rows, 4, figsize=(16, 3.2 * rows), squeeze=False)
        for ax, (mode, (q, obj, stand)) in zip(axes.ravel(), snapshots.items(), strict=False):
            img = out / f"hand_{mode}.png"
            pose = (obj.position, obj.orientation)
            render_png(q, pose, img, width=400, height=300, stand=stand)
            ax.imshow(mpimg.imread(img))
            ax.set_title(mode)
        for ax in axes.ravel():
            ax.axis("off")
        fig.tight_layout()
        path = out / "contact_sheet.png"
        fig.savefig(path, dpi=80)
        plt.close(fig)
        written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    """Run the demo; exit 1 if the grasp was lost or the controller faulted."""
    p = Parser(prog="rollerctl demo", description=__doc__.split("\n")[0])
    p.add_argument(
        "--out", type=output_dir, default="demo_out", help="output folder (plots, logs, results)"
    )
    p.add_argument("--prefix", default="rollerctl/demo", help="key prefix of this demo")
    p.add_argument("--speed", type=positive_float, default=1.0, help="sim speed (1 = real time)")
    p.add_argument("--rate", type=positive_float, default=500.0, help="controller rate [Hz]")
    p.add_argument("--transition-s", type=positive_float, default=2.5, help="mode change [s]")
    p.add_argument("--startup-timeout", type=positive_float, default=60.0, help="[s]")
    p.add_argument(
        "--goals",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="run the goals section through `rollerctl planner` first (default: yes)",
    )
    p.add_argument(
        "--record",
        action=argparse.BooleanOptionalAction,
        default=importlib.util.find_spec("mcap") is not None,
        help="record the run to OUT/run.mcap with `rollerctl record` (default: if installed)",
    )
    args = p.parse_args(argv)
    missing = [
        name for name in ("pybullet", "matplotlib") if importlib.util.find_spec(name) is None
    ]
    if missing:  # before a minute of waiting for a sim that cannot start, or a run without plots
        raise MissingOptionalDependency(
            f"the demo needs {' and '.join(missing)}, from the 'sim' and 'viz' extras: "
            "pip install 'rollerctl[sim,viz]'"
        )
    out = Path(args.out)
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    print(
        f"rollerctl demo: {'orientation goals, then ' if args.goals else ''}"
        f"{len(SCRIPT)} segments through every configuration of Table II"
    )
    try:
        results, extra = run_script(args, out)
    except SystemExit as error:
        print(error, file=sys.stderr)
        return 2
    print()
    print(render_table(results))
    goals = extra["goals"]
    if goals:
        print()
        print(render_goals_table(goals))
        keep_goal = (
            "name", "rotation_deg", "state", "reason", "plan", "segments", "time_s",
            "error_deg", "centre_mm", "estimate_deg",
        )  # fmt: skip
        rows_goal = [{k: getattr(g, k) for k in keep_goal} for g in goals]
        (out / "goals.json").write_text(json.dumps(rows_goal, indent=1))
    keep = (
        "label", "mode", "axis", "commanded", "achieved", "error_pct", "drift_mm", "held",
        "controller",
    )  # fmt: skip
    rows = [{k: getattr(r, k) for k in keep} for r in results]
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    for path in write_plots(results, extra["snapshots"], out):
        print(f"wrote {path}")
    if goals:
        print(f"wrote {write_goals_plot(goals, out)}")
    from rollerctl.params import HAND, NOMINAL_SPHERE

    fig5 = fig5_summary(results, NOMINAL_SPHERE.radius, HAND.roller_radius)
    if fig5:
        print(
            f"Fig. 5 circuit: R1 {fig5['R1_mm']:.1f} mm, R2 {fig5['R2_mm']:.1f} mm, "
            f"dz {fig5['dz_mm']:.1f} mm -> net R_X {fig5['net_rx_rad']:+.3f} rad "
            f"(dz(1/R1 - 1/R2) = {fig5['predicted_rx_rad']:+.3f} rad), "
            f"centre back within {fig5['centre_return_mm']:.1f} mm"
        )
        (out / "fig5.json").write_text(json.dumps(fig5, indent=1))
    if args.record:
        print(f"wrote {out / 'run.mcap'} (every key as ROS 2 messages; docs/ros2.md)")
    for step, outcome in extra["lifecycle"].items():
        print(f"{step}: {outcome}")
    lost = [r.label for r in results if not r.held]
    faults = [f"{r.label} ({r.controller})" for r in results if r.controller.startswith("fault")]
    if faults:
        print(f"controller FAULT during: {'; '.join(faults)}")
    if lost:
        print(f"grasp LOST during: {', '.join(lost)}")
    dropped = "NOT on its stand" in extra["lifecycle"].get("release", "")
    if dropped:
        print("the released ball is NOT on its stand")
    failed_goals = [g.name for g in goals if not g.passed]
    if failed_goals:
        print(f"goals NOT reached within the bounds: {', '.join(failed_goals)}")
    if lost or faults or dropped or failed_goals:
        return 1
    print("grasp held through every segment")
    return 0
