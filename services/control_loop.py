"""The control loop around the pure controller: what the service does each tick, clock injected.

One :class:`ControlLoop` per process drives :class:`rollerctl.control.Controller`: the
controller service over Zenoh, the lockstep simulation, the benchmark and the tests all go
through it. Per tick (:meth:`ControlLoop.tick`), given the latest samples and their receive
times on the loop's clock:

- **state**: no fresh ``state/joints`` (older than ``state_timeout_s``) → no command (the
  bridge's or sim's watchdog holds), logged once when it goes stale and once when it comes
  back; a state that lacks a joint is rejected (``incomplete``), one that moved a joint
  farther than its velocity limit allows since the last one is rejected (``suspect_jump``);
- **twist**: none fresh (older than ``twist_timeout_s``) → zero twist, grasp held;
- **time**: the estimate and the joint references integrate the time since the previous
  step, up to ``max_catch_up_s`` (a tick that comes late after a stall catches the motion
  up); the command's limits look one nominal period ahead;
- **mode**: :meth:`ControlLoop.set_mode` sets the goal; the coupling weights of Table II
  follow the active configuration;
- **failure**: a tick that raises or does not solve answers with :meth:`hold_command`, built
  from the controller's own last good command (rollers stopped, positions and grip kept),
  never from the message that made the tick fail.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from rollerctl.configurations import MODES, coupling_weights
from rollerctl.configurations import TWIST_AXES as AXES
from rollerctl.contact import pose_from_position
from rollerctl.control import Command, Controller, Diagnostics, Target
from rollerctl.control import JointState as MeasuredJoints
from rollerctl.control.grasp_health import GraspHealth
from rollerctl.control.lifecycle import HOLDING, GraspLifecycle
from rollerctl.control.twist_shaping import TwistShaper, speed_bound
from rollerctl.exceptions import NoContactSolution
from rollerctl.messages import GraspState, JointCommand, JointState, ObjectState
from rollerctl.params import FINGERS, JOINT_NAMES
from rollerctl.ratelimit import RateLimitedLog

__all__ = ["MAX_CATCH_UP_S", "STALE_LOG_INTERVAL_S", "ControlLoop", "LoopStats", "TickOutput"]

#: Longest time [s] a tick integrates (estimate, joint references). Bounded so that the jump
#: of a proximal reference (≤ 7°/s × 30 ms = 0.2°) stays well inside the 1° preload.
MAX_CATCH_UP_S = 0.03
#: A commanded axis delivered below this fraction of its command is reported as limited.
LIMITED_FRACTION = 0.9
#: Commands below these [m/s], [rad/s] are not judged (numerical noise, zero commands).
_JUDGED = np.array([1e-4] * 3 + [1e-3] * 3)
#: A joint may move this much farther than its velocity limit over the time between two
#: states (and this many seconds of slack) before the state is suspect.
JUMP_FACTOR = 1.5
JUMP_SLACK_S = 0.05
#: A state whose names are in this order needs no reordering.
_JOINT_NAME_LIST = list(JOINT_NAMES)
#: At most one "state/joints stale" line (and its "fresh again") per this many seconds [s];
#: the next line counts the ones left out, and ``waiting_state_ticks`` counts every tick.
STALE_LOG_INTERVAL_S = 10.0

log = logging.getLogger("rollerctl.controller")


@dataclass
class LoopStats:
    """Counters and the last tick's figures (read by the status publisher)."""

    ticks: int = 0
    tick_errors: int = 0
    stale_twist_ticks: int = 0
    waiting_state_ticks: int = 0
    rejected_incomplete: int = 0
    rejected_suspect_jump: int = 0
    mode_changes: int = 0
    refused_not_holding: int = 0  # twists and modes refused while the hand holds nothing
    twist_clipped_ticks: int = 0  # ticks whose commanded twist exceeded the speed bound
    holds: int = 0
    last_tick_us: float = 0.0
    max_tick_us: float = 0.0
    qp_status: str = "init"
    qp_iterations: int = 0
    configuration: str = ""
    transition_progress: float = 1.0
    remainder_norm: float = 0.0
    detail: str = "starting"
    grasp: GraspHealth | None = None  # the last tick's per-finger contact state
    remainder: tuple[float, ...] = (0.0,) * 6  # ν_d − ν of the last solved tick
    limited: str = ""  # the commanded axes delivered below LIMITED_FRACTION, and why
    clipped: str = ""  # the commanded axes beyond the goal configuration's speed bound
    warning: str = ""  # what did not go as planned in the last transition
    tick_us: list[float] = field(default_factory=list)  # recent tick times (bounded)
    lifecycle: str = HOLDING  # open, closing, holding or releasing

    def record_tick_us(self, us: float, keep: int = 4096) -> None:
        """Keep a tick's duration [µs] (the last ``keep``)."""
        self.last_tick_us = us
        self.max_tick_us = max(self.max_tick_us, us)
        self.tick_us.append(us)
        if len(self.tick_us) > keep:
            del self.tick_us[: len(self.tick_us) - keep]


@dataclass(frozen=True)
class TickOutput:
    """What a tick sends: a joint command (or None: send nothing) and its diagnostics."""

    command: JointCommand | None
    diagnostics: Diagnostics | None
    measured: bool = False  # an external pose measurement was blended in this tick
    orientation_known: bool = True  # the controller knows the estimate's orientation
    orientation_uncertainty_rad: float | None = None  # how far it may be off (None: unknown)
    lifecycle: str = HOLDING  # the grasp's lifecycle state (rollerctl.control.lifecycle)
    lifecycle_reason: str = ""  # why the last close or release ended as it did

    def grasp_state(self, stamp: float) -> GraspState | None:
        """``state/grasp`` from the tick's grasp health (None before the first judgement).

        Outside ``holding`` no finger is judged: the lifecycle state and its reason.
        """
        if self.lifecycle != HOLDING:
            return GraspState(
                contact={},
                grip={},
                reason=self.lifecycle_reason,
                stamp=stamp,
                lifecycle=self.lifecycle,
            )
        diag = self.diagnostics
        if diag is None or diag.grasp is None:
            return None
        grip = {} if self.command is None else self.command.as_dict()
        return GraspState(
            contact={str(i): state for i, state in diag.grasp.states.items()},
            grip={
                str(i): abs(grip[f"proximal_{i}"][2]) for i in FINGERS if f"proximal_{i}" in grip
            },
            reason=diag.grasp.reason,
            stamp=stamp,
        )

    def object_state(self, stamp: float) -> ObjectState | None:
        """``state/object`` from the tick's estimate (None without one)."""
        if self.diagnostics is None:
            return None
        pose: pin.SE3 = self.diagnostics.object_pose_G
        quat = pin.Quaternion(pose.rotation)
        return ObjectState(
            position=pose.translation.tolist(),
            orientation=[quat.x, quat.y, quat.z, quat.w],
            linear=self.diagnostics.twist[:3].tolist(),
            angular=self.diagnostics.twist[3:].tolist(),
            source="feedback" if self.measured else "odometry",
            stamp=stamp,
            orientation_known=self.orientation_known,
            orientation_uncertainty_rad=self.orientation_uncertainty_rad,
        )


def limited_axes(twist_G: np.ndarray, diag: Diagnostics) -> str:
    """The commanded axes delivered short, as "T_Y at 62 % (joint limit: roller_1)".

    An axis is judged when its command exceeds numerical noise; it is limited when the QP's
    twist carries less than :data:`LIMITED_FRACTION` of it along the command. The reason is
    the workspace edge (no grip holds the object further along it: rollerctl.control.hold),
    else the joints on a bound of the box, else that the configuration cannot produce it
    (Table II's "none" or a coupling that the other axes' commands forbid).
    """
    judged = np.abs(twist_G) > _JUDGED
    if not judged.any():
        return ""
    fraction = np.divide(diag.twist, twist_G, out=np.ones(6), where=judged)
    short = np.flatnonzero(judged & (fraction < LIMITED_FRACTION))
    if not len(short):
        return ""
    limits = diag.active_limits
    why = f"joint limit: {', '.join(limits)}" if limits else f"not a motion of {diag.goal} alone"
    groups: dict[str, list[str]] = {}
    for k in short:
        name = f"{AXES[k][0]}_{AXES[k][1]}"
        reason = "at the workspace edge" if name in diag.edge else why
        groups.setdefault(reason, []).append(f"{name} at {100 * fraction[k]:.0f} %")
    return ", ".join(f"{', '.join(axes)} ({reason})" for reason, axes in groups.items())


class ControlLoop:
    """Mode, timeouts, catch-up, message conversion and safe holds around a controller."""

    def __init__(
        self,
        controller: Controller,
        period_s: float,
        twist_timeout_s: float = 0.2,
        state_timeout_s: float = 0.1,
        max_catch_up_s: float = MAX_CATCH_UP_S,
        clock: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
        lifecycle: GraspLifecycle | None = None,
    ) -> None:
        """A loop at ``period_s`` [s] on ``clock`` (monotonic [s]); stamps from ``wall_clock``.

        ``lifecycle``: the grasp's (default: holding the controller's assumed grasp).
        """
        self.controller = controller
        self.period_s = period_s
        self.twist_timeout_s = twist_timeout_s
        self.state_timeout_s = state_timeout_s
        self.max_catch_up_s = max_catch_up_s
        self.clock, self.wall_clock = clock, wall_clock
        self.goal = controller.goal
        self.stats = LoopStats(configuration=controller.active)
        self.errors_log = RateLimitedLog(log, 2.0)
        # a loaded machine stalls the sim for 0.1 s now and then: one line per 10 s, counted
        self.stale_log = RateLimitedLog(log, STALE_LOG_INTERVAL_S)
        self._stale_logged = False  # the current staleness was logged (so is its end)
        self._last_step_s: float | None = None
        self._last_good: JointCommand | None = None
        self._last_state: tuple[np.ndarray, float] | None = None  # (positions, receive time)
        self._state_stale = False
        self._velocity_limit = controller.model.velocity_limit_rad_s
        self.lifecycle = lifecycle or GraspLifecycle(
            controller.model, state=HOLDING, configuration_name=controller.active
        )
        self.stats.lifecycle = self.lifecycle.state
        self.shaper = TwistShaper(self._speed_bound, controller.settings)
        for name in MODES:  # 3–9 ms each: here, not on the first tick of a new goal
            self.shaper.prepare(name)

    def _speed_bound(self, name: str) -> np.ndarray:
        """Configuration ``name``'s speed bound for the controller's object (inf: no grasp)."""
        ctl = self.controller
        try:
            grasp = ctl.nominal_grasp(name)
        except NoContactSolution:
            grasp = None
        return speed_bound(ctl.model, ctl.shape, ctl.settings, grasp, self.period_s)

    def set_mode(self, mode: str) -> bool:
        """Make ``mode`` the goal configuration; False (logged) for an unknown name.

        A mode command also re-arms a controller that holds after a fault (the grasp is
        judged afresh: with no object it faults again within the loss time).
        """
        if mode not in MODES:
            self.errors_log.warning("mode", "mode %r refused", mode)
            return False
        if not self.lifecycle.holding:
            self.stats.refused_not_holding += 1
            self.errors_log.warning(
                "not_holding", "mode %s refused: the hand is %s", mode, self.lifecycle.state
            )
            return False
        if self.controller.fault is not None:
            log.info("re-armed after: %s", self.controller.fault)
            self.controller.clear_fault()
        if mode != self.goal:
            self.goal = mode
            self.stats.mode_changes += 1
            # Not "100 %" of a transition that has not started (the next tick says how far).
            self.stats.transition_progress = 0.0
            log.info("configuration goal -> %s", mode)
        return True

    def grasp(
        self, configuration_name: str, radius_m: float | None = None, pickup: bool = False
    ) -> bool:
        """Close on the object in ``configuration_name`` (from open); False, logged: refused.

        ``radius_m``: the object's size, when given, must be the one the controller was
        started for (its grip and grasps are built for it). ``pickup``: draw a ball up
        from a table instead (:meth:`GraspLifecycle.pickup`; it ends in HHH, whatever
        ``configuration_name``).
        """
        life, shape = self.lifecycle, self.controller.shape
        radius = getattr(shape, "radius_m", None)
        theta = life.measured_rad
        why = ""
        if configuration_name not in MODES:
            why = f"unknown configuration {configuration_name!r}"
        elif theta is None:
            why = "no state/joints yet"
        elif life.state != "open":
            why = f"the hand is {life.state}, not open"
        elif radius_m is not None and radius is not None and abs(radius_m - radius) > 1e-3:
            why = (
                f"a {1e3 * radius_m:.0f} mm ball: the controller was started for "
                f"{1e3 * radius:.0f} mm (--radius)"
            )
        if why:
            what = "pick-up" if pickup else "grasp"
            self.errors_log.warning("grasp", "%s refused: %s", what, why)
            life.reason = f"{what} refused: {why}"
            return False
        if pickup:
            life.pickup(theta, shape)
            log.info("picking up: drawing the ball in")
            return True
        life.close(theta, configuration_name, shape)
        log.info("closing in %s", configuration_name)
        return True

    def release(self) -> bool:
        """Let go of the object (or open the hand): rollers stopped, fingers opening."""
        theta = self.lifecycle.measured_rad
        if self._last_state is not None:
            theta = self._last_state[0]
        if theta is None:
            self.errors_log.warning("grasp", "release refused: no state/joints yet")
            return False
        self.lifecycle.release(theta)
        self.controller.clear_fault()
        log.info("releasing")
        return True

    def hold_command(self) -> JointCommand | None:
        """Rollers stopped, every joint at the last good command's target and grip (or None)."""
        good = self._last_good
        if good is None:
            return None
        return JointCommand(
            name=list(good.name),
            position=list(good.position),
            velocity=[0.0] * len(good.name),
            effort=list(good.effort),
            stamp=self.wall_clock(),
        )

    def tick(
        self,
        state: JointState | None,
        state_received_s: float,
        twist_G: np.ndarray | None,
        twist_received_s: float,
        measured: ObjectState | None = None,
    ) -> TickOutput:
        """One tick on the latest samples and their receive times (on the loop's clock)."""
        t0 = time.perf_counter()
        now = self.clock()
        s = self.stats
        if state is None or now - state_received_s > self.state_timeout_s:
            s.waiting_state_ticks += 1
            s.detail = "waiting for state/joints"
            if not self._state_stale and state is not None:
                self._stale_logged = self.stale_log.warning(
                    "stale", "state/joints stale (%.0f ms old): no commands",
                    1e3 * (now - state_received_s),
                )  # fmt: skip
            self._state_stale = True
            self._last_step_s = None
            self._last_state = None
            return TickOutput(None, None)
        if self._state_stale:
            if self._stale_logged:
                log.info("state/joints fresh again")
            self._state_stale = False
        joints = self._accept(state, state_received_s)
        if joints is None:
            return self._hold("rejected state/joints")
        if twist_G is None or now - twist_received_s > self.twist_timeout_s:
            s.stale_twist_ticks += 1
            twist_G = np.zeros(6)
        elapsed = (
            self.period_s
            if self._last_step_s is None
            else min(max(now - self._last_step_s, 1e-4), self.max_catch_up_s)
        )
        self._last_step_s = now
        ctl = self.controller
        if not self.lifecycle.holding:
            self.shaper.reset()
            return self._lifecycle_tick(joints, twist_G, elapsed)
        try:
            if measured is not None:
                ctl.correct(
                    pose_from_position(np.array(measured.position), np.array(measured.orientation))
                )
            shaped = self.shaper.shape(twist_G, self.goal, elapsed)
            if self.shaper.clipped:
                s.twist_clipped_ticks += 1
                if self.shaper.clipped != s.clipped:
                    self.errors_log.warning(
                        "clipped", "cmd/twist beyond %s's speed bound: %s", self.goal,
                        self.shaper.clipped,
                    )  # fmt: skip
            s.clipped = self.shaper.clipped
            target = Target(shaped, self.goal, coupling_weights(ctl.active, shaped))
            command, diag = ctl.step(joints, target, elapsed_s=elapsed, horizon_s=self.period_s)
        except Exception as error:  # a tick never takes the process down
            s.tick_errors += 1
            self.errors_log.error("tick", "tick failed, holding: %r", error)
            return self._hold(f"tick error: {error}")
        if diag.status != "solved" and s.qp_status == "solved":
            if diag.status.startswith("fault"):
                log.error("%s: rollers stopped, joints held", diag.status)
            else:
                log.warning("QP %s at theta=%s", diag.status, joints.position_rad.tolist())
        s.qp_status, s.qp_iterations = diag.status, diag.iterations
        s.configuration, s.transition_progress = diag.configuration, diag.progress
        s.remainder_norm = float(np.linalg.norm(diag.remainder))
        s.remainder = tuple(diag.remainder.tolist())
        s.limited = limited_axes(shaped, diag) if diag.status == "solved" else ""
        s.grasp = diag.grasp
        if diag.warning != s.warning:
            if diag.warning:
                log.warning("transition: %s", diag.warning)
            s.warning = diag.warning
        if diag.status != "solved":
            out = self._hold(
                diag.status if diag.status.startswith("fault") else f"qp {diag.status}"
            )
            return self._estimated(out.command, diag, measured is not None)
        cmd = self._message(command)
        self._last_good = cmd
        s.ticks += 1
        s.detail = "running"
        s.record_tick_us((time.perf_counter() - t0) * 1e6)
        return self._estimated(cmd, diag, measured is not None)

    def _estimated(
        self, command: JointCommand | None, diag: Diagnostics, measured: bool
    ) -> TickOutput:
        """A controller tick's output, with what its estimate knows of the orientation."""
        ctl = self.controller
        return TickOutput(
            command, diag, measured, ctl.orientation_known, ctl.orientation_uncertainty_rad
        )

    def _lifecycle_tick(
        self, joints: MeasuredJoints, twist_G: np.ndarray, elapsed_s: float
    ) -> TickOutput:
        """Open, closing or releasing: the lifecycle commands the joints; twists are refused."""
        life, s = self.lifecycle, self.stats
        before = life.state
        life.update(joints.position_rad, joints.velocity_rad_s, elapsed_s)
        if life.state != before:
            log.info("grasp %s -> %s%s", before, life.state, f": {life.reason}" * bool(life.reason))
        s.lifecycle = life.state
        if life.holding:  # the object found: the controller starts from it
            self.controller.reset(life.found_pose_G, life.configuration, orientation_known=False)
            self.goal = life.configuration
            s.detail = "running"
            return TickOutput(self.hold_command(), None, orientation_known=False)
        if twist_G.any():
            s.refused_not_holding += 1
            self.errors_log.warning("not_holding", "cmd/twist refused: the hand is %s", life.state)
        s.detail = life.state if not life.reason else f"{life.state} ({life.reason})"
        s.qp_status, s.configuration, s.transition_progress = "idle", life.configuration, 1.0
        cmd = self._message(life.targets())
        self._last_good = cmd
        s.ticks += 1
        return TickOutput(
            cmd,
            None,
            orientation_known=False,
            lifecycle=life.state,
            lifecycle_reason=life.reason,
        )

    def _message(self, command: Command) -> JointCommand:
        """``cmd/joints`` of a command, stamped now."""
        return JointCommand(
            name=list(command.names),
            position=command.position_rad.tolist(),
            velocity=command.velocity_rad_s.tolist(),
            effort=command.effort.tolist(),
            stamp=self.wall_clock(),
        )

    def _accept(self, state: JointState, received_s: float) -> MeasuredJoints | None:
        """The measured joints of a complete, plausible state (None: rejected and counted)."""
        if state.name == _JOINT_NAME_LIST:  # the usual case: every joint, in order
            theta, theta_dot = np.array(state.position), np.array(state.velocity)
            effort = np.array(state.effort)
        else:
            by_name = state.as_dict()
            missing = [n for n in JOINT_NAMES if n not in by_name]
            if missing:
                self.stats.rejected_incomplete += 1
                self.errors_log.warning("incomplete", "state/joints lacks %s: rejected", missing)
                return None
            theta = np.array([by_name[n][0] for n in JOINT_NAMES])
            theta_dot = np.array([by_name[n][1] for n in JOINT_NAMES])
            effort = np.array([by_name[n][2] for n in JOINT_NAMES])
        last = self._last_state
        if last is not None and received_s > last[1]:
            reach = self._velocity_limit * (JUMP_FACTOR * (received_s - last[1]) + JUMP_SLACK_S)
            if np.any(np.abs(theta - last[0]) > reach):
                self.stats.rejected_suspect_jump += 1
                self.errors_log.warning(
                    "jump", "state/joints moved beyond the velocity limits: rejected"
                )
                return None
        if last is None or received_s > last[1]:
            self._last_state = (theta, received_s)
        return MeasuredJoints(theta, theta_dot, effort)

    def _hold(self, reason: str) -> TickOutput:
        self.shaper.reset()
        self.stats.holds += 1
        self.stats.detail = reason
        return TickOutput(self.hold_command(), None)
