"""The pure per-tick controller: ``step(joint_state, target, elapsed_s, horizon_s)``.

Each tick: the estimate integrates the last tick's no-slip rows over the elapsed time and
is fitted to the measured contacts; the kinematics and the contacts are computed once (the
:class:`~rollerctl.control.context.TickContext`); the layout of the (active, goal) pair
gives the terms, constraints and limits that :func:`~rollerctl.control.problem.assemble`
stacks into one QP; the backend solves it; the transition, the yielding policy and the
reference turn the solution into a joint command. No I/O: the process around it owns the
network and the clock (:mod:`rollerctl.services.control_loop`).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pinocchio as pin

from rollerctl.configurations import Grasp, nominal_grasp
from rollerctl.contact import ObjectShape, Sphere
from rollerctl.control.centre_hold import CentreHold, held_axes
from rollerctl.control.centring import Centring
from rollerctl.control.command import JointReference, joint_command
from rollerctl.control.context import N_NU, N_Q, TickContext
from rollerctl.control.diagnostics import Diagnostics
from rollerctl.control.grasp_health import GraspHealth, GraspMonitor
from rollerctl.control.grip import GripTable
from rollerctl.control.hold import Hold
from rollerctl.control.interface import Command, JointState, Target
from rollerctl.control.layout import Layout, make_layout
from rollerctl.control.problem import QPProblem, assemble
from rollerctl.control.roles import CONTROL_ROLES, DRIVING, Role
from rollerctl.control.settings import DEFAULT_SETTINGS, ControllerSettings
from rollerctl.control.solvers import QPSolver, make_solver
from rollerctl.control.transition import Transition
from rollerctl.control.yielding import Yielding
from rollerctl.estimation import fit_centre
from rollerctl.exceptions import ContactError
from rollerctl.grasp_force import grip_table
from rollerctl.linalg import clamp
from rollerctl.model import PROXIMAL_IDX, HandModel, RollerKinematics
from rollerctl.odometry import ORIENTATION_DRIFT, TURN_DRIFT, Odometry
from rollerctl.params import NOMINAL_SPHERE

__all__ = ["PHASES", "Controller"]

PHASES = ("estimate", "hold", "context", "assembly", "solve", "command")
#: Every linear axis (X, Y, Z): what the turn hold holds (read-only, shared by every tick).
_ALL_LINEAR = np.ones(3, dtype=bool)
_ALL_LINEAR.flags.writeable = False


class Controller:
    """The per-tick controller: estimate, active configuration, layouts and solver workspace."""

    def __init__(
        self,
        model: HandModel | None = None,
        configuration_name: str = "VVV",
        object_pose_G: pin.SE3 | None = None,
        shape: ObjectShape | None = None,
        settings: ControllerSettings = DEFAULT_SETTINGS,
        grip: dict[str, np.ndarray] | None = None,
        object_mass_kg: float = NOMINAL_SPHERE.mass_kg,
        friction: float = NOMINAL_SPHERE.friction,
        torsional_friction_m: float = NOMINAL_SPHERE.torsional_friction_m,
        grip_margin: float = 2.0,
        effort_limits: np.ndarray | None = None,
        solver: QPSolver | None = None,
    ) -> None:
        """Start the estimate at the nominal grasp (unless given) and allocate the solver.

        Args:
            model: the hand model (loaded from the URDF when omitted).
            configuration_name: the configuration the hand starts in.
            object_pose_G: initial object pose (default: the nominal grasp's).
            shape: the object shape (default: the nominal sphere).
            settings: weights, gains, tolerances, solver backend.
            grip: effort limits (9) per configuration; default: the grip-force QP of
                :mod:`rollerctl.grasp_force` for ``object_mass_kg``, ``friction`` and
                ``grip_margin`` at each configuration's nominal grasp.
            object_mass_kg: object mass for the grip table [kg].
            friction: Coulomb friction coefficient for the grip table.
            torsional_friction_m: the contacts' torsional friction [m] (moment per newton of
                normal force), for the grip where the object is (:mod:`~.hold`).
            grip_margin: factor on gravity the grip must resist.
            effort_limits: one fixed effort vector (9) for every configuration (overrides
                ``grip``). A given grip (``grip`` or ``effort_limits``) is used as it is:
                only the default table is raised where the object needs more.
            solver: the QP backend (default: the one ``settings.solver_backend`` names).
        """
        self.model = model or HandModel()
        self.settings = settings
        self.shape = shape or Sphere(NOMINAL_SPHERE.radius)
        radius = getattr(self.shape, "radius_m", NOMINAL_SPHERE.radius)
        self.layout = make_layout(self.model, configuration_name, configuration_name, settings)
        #: Whether the estimate's orientation is known: only from a given pose, a measured
        #: one (``correct``) or a ``reset``, never from the assumed nominal grasp.
        self.orientation_known = object_pose_G is not None
        self._nominal_grasps: dict[str, Grasp] = {}
        if object_pose_G is None:
            grasp = self.nominal_grasp(self.layout.goal)
            object_pose_G = pin.SE3(np.eye(3), grasp.object_position_G.copy())
        self.odometry = Odometry(object_pose_G)
        if effort_limits is not None:
            self.grip = GripTable.uniform(effort_limits)
        elif grip is not None:
            self.grip = GripTable(grip)
        else:
            self.grip = GripTable(
                grip_table(self.model, radius, object_mass_kg, friction, grip_margin)
            )
        #: The grip where the object is and the workspace edge (None: a given grip).
        self.hold = (
            Hold(
                self.model,
                self.shape,
                object_mass_kg,
                friction,
                torsional_friction_m,
                grip_margin,
                settings,
            )
            if effort_limits is None and grip is None
            else None
        )
        self.solver = solver or make_solver(settings)
        self._nominal_centres: dict[str, np.ndarray] = {}
        #: The transition under way (its stages, the running one), or the settled configuration.
        self.transition = Transition(settings, self.nominal_centre_G)
        self.transition.settle_at(configuration_name)
        self._entered = self.transition.entered  # the stage whose layout is in force
        self.reference = JointReference(settings.reference_band_rad)
        self.yielding = Yielding(settings)
        self.centre_hold = CentreHold(
            settings.centre_hold_gain_1_s,
            settings.centre_hold_band_m,
            settings.centre_hold_speed_m_s,
        )
        #: Holds the centre where a turn of fingers 1 and 2 started (no band: the turn's).
        self.turn_hold = CentreHold(
            settings.turn_hold_gain_1_s, math.inf, settings.turn_hold_speed_m_s
        )
        self._layouts: dict[tuple[str, str], Layout] = {}
        self.last_problem: QPProblem | None = None
        self.last_command: Command | None = None
        self.grasp_monitor = GraspMonitor(settings)
        self._expected_press = np.zeros(3)  # the last command's press per finger [rad]
        self._last_theta_rad: np.ndarray | None = None  # the last tick's measured angles
        self._continuous = ~np.isfinite(self.model.upper_rad)  # joints without end stops
        #: Why the controller holds instead of manipulating (a lost object), until cleared.
        self.fault: str | None = None
        #: Where the last tick's time went [µs]: estimate, hold, context, assembly, solve, command.
        self.phase_us: dict[str, float] = dict.fromkeys(PHASES, 0.0)

    @property
    def active(self) -> str:
        """The active configuration (the transition's source while one runs)."""
        return self.layout.source

    @property
    def goal(self) -> str:
        """The goal configuration."""
        return self.transition.goal

    @property
    def settled(self) -> bool:
        """The goal configuration is active and its transition done (no stage left)."""
        return self.transition.settled

    @property
    def transition_stages(self) -> tuple[str, ...]:
        """The stages of the last transition ("centre", "turn", "seat", "settle")."""
        return self.transition.stages

    @property
    def centring(self) -> Centring | None:
        """The centring stage of the transition under way, if it is in one."""
        return self.transition.centring

    @property
    def object_pose_G(self) -> pin.SE3:
        """The current object estimate."""
        return self.odometry.pose_G

    @property
    def orientation_uncertainty_rad(self) -> float | None:
        """How far the estimate's orientation may be off [rad] (None: it is not known)."""
        return self.odometry.orientation_uncertainty_rad if self.orientation_known else None

    @property
    def effort_limits(self) -> np.ndarray:
        """Effort limits of the command: the grip of the active and goal configurations.

        With the default table, raised to what the object needs where it is (:mod:`~.hold`).
        """
        table = self.grip.effort(self.active, self.goal)
        return table if self.hold is None else self.hold.efforts(table)

    def layout_for(self, source: str, goal: str) -> Layout:
        """The layout of a pair of configurations (built once per pair)."""
        layout = self._layouts.get((source, goal))
        if layout is None:
            layout = self._layouts[(source, goal)] = make_layout(
                self.model, source, goal, self.settings
            )
        return layout

    def reset(
        self,
        object_pose_G: pin.SE3,
        configuration_name: str | None = None,
        orientation_known: bool = True,
    ) -> None:
        """Restart the estimate (and optionally the configuration) from a pose.

        ``orientation_known``: False when only the centre is known (found by a close).
        """
        self.odometry.reset(object_pose_G)
        self.orientation_known = orientation_known
        if configuration_name is not None:
            self.transition.settle_at(configuration_name)
            self._follow_transition()
        self.last_problem = None
        self.last_command = None
        self._last_theta_rad = None
        self._expected_press[:] = 0.0
        self.yielding.reset()
        self.reference.reset()
        if self.hold is not None:
            self.hold.reset()
        self.clear_fault()

    def clear_fault(self) -> None:
        """Manipulate again after a fault: the grasp is judged afresh.

        The joint references restart from the measurement (a fault's holds left the fingers
        on their last targets, with no press to judge), so the next command presses again.
        """
        self.fault = None
        self.grasp_monitor.reset()
        self.reference.reset()
        self.centre_hold.reset()
        self._expected_press[:] = 0.0

    def correct(self, measured_pose_G: pin.SE3, gain: float = 0.1) -> None:
        """Blend an external object pose measurement into the estimate (orientation known)."""
        self.odometry.correct(measured_pose_G, gain)
        self.orientation_known = True

    def contact_fingers(self) -> tuple[int, ...]:
        """Fingers touching the object (driving or supporting) in the current layout."""
        return self.layout.pressing

    def step(
        self, joint_state: JointState, target: Target, elapsed_s: float, horizon_s: float
    ) -> tuple[Command, Diagnostics]:
        """One tick: estimate, context, QP, command.

        Args:
            joint_state: measured joint angles and rates (JOINT_NAMES order).
            target: desired twist and configuration.
            elapsed_s: time since the previous measurement [s]: what the estimate and the
                joint reference integrate.
            horizon_s: time the command covers [s]: what the joint limits, the gap
                corrections and the rate references look ahead.

        Returns:
            The command and the tick's diagnostics. A failed solve or an invalid input gives
            a safe command (zero rates, positions held within limits) with its status.
        """
        theta = np.asarray(joint_state.position_rad, dtype=float)
        theta_dot = np.asarray(joint_state.velocity_rad_s, dtype=float)
        twist_d = np.asarray(target.twist, dtype=float)
        shapes_ok = theta.shape == theta_dot.shape == (N_Q,) and twist_d.shape == (N_NU,)
        times_ok = 0.0 < elapsed_s < math.inf and 0.0 < horizon_s < math.inf
        finite = shapes_ok and np.isfinite(np.concatenate((theta, theta_dot, twist_d))).all()
        if not (finite and times_ok and target.configuration in CONTROL_ROLES):
            return self._safe(theta, "invalid input", target)
        clock = time.perf_counter
        t0 = clock()
        if target.configuration != self.goal:  # a new transition (or its cancellation)
            roles = self.layout_for(self.active, target.configuration).roles
            joining = tuple(i for i, r in roles.items() if r is Role.APPROACH)
            self.transition.start(
                self.active, target.configuration, joining, self.odometry.pose_G.translation
            )
            self._follow_transition()
        health = None
        moved = self._joint_motion(theta, theta_dot, elapsed_s)
        if self.last_problem is not None:  # the estimate, with last tick's no-slip rows
            drift = TURN_DRIFT if self.transition.turning_fingers_1_2 else ORIENTATION_DRIFT
            self.odometry.integrate(self.last_problem.odometry_rows(), moved, elapsed_s, drift)
            health = self._judge_grasp(
                theta, theta_dot, joint_state.effort_nm, elapsed_s, bool(twist_d.any())
            )
            if health.lost and self.fault is None:
                self.fault = health.reason
                self.orientation_known = False  # whatever the object did, unseen
        if self.fault is not None:
            self.centre_hold.reset()
            if self.hold is not None:
                self.hold.reset()
            return self._safe(theta, f"fault: {self.fault}", target, grasp=health)
        self.model.update(theta)
        rollers = self.model.roller_kinematics()
        self._fit_contacts(rollers)
        held = self._centre(target, twist_d, elapsed_s)
        t1 = clock()
        held = self._limit_to_workspace(rollers, held, elapsed_s)
        t1b = clock()
        try:
            ctx = TickContext.build(
                self.model,
                rollers,
                theta,
                self.odometry.pose_G,
                self.shape,
                self.layout.fingers,
                horizon_s,
            )
            t2 = clock()
            problem = assemble(ctx, self.layout, held)
        except ContactError as exc:
            return self._safe(theta, f"contact: {exc}", target)
        self.last_problem = problem
        t3 = clock()
        solution = self.solver.solve(problem)
        t4 = clock()
        x = solution.x
        if x is None or not np.isfinite(x).all():
            return self._safe(theta, solution.status, target, solution.iterations)
        x = clamp(x, problem.lb, problem.ub)
        progress = self.transition.advance(
            problem.pivot_error_rad, problem.approach_gap_m, theta_dot, x[:N_Q], elapsed_s
        )
        self._follow_transition()
        q_dot, nu = x[:N_Q], x[N_Q:]
        command = self._command(theta, q_dot, nu, problem, elapsed_s)
        self.last_command = command
        t5 = clock()
        stamps = (t0, t1, t1b, t2, t3, t4, t5)
        for name, a, b in zip(PHASES, stamps[:-1], stamps[1:], strict=True):
            self.phase_us[name] = 1e6 * (b - a)
        diag = Diagnostics(
            twist=nu.copy(),
            remainder=twist_d - nu,
            status=solution.status,
            iterations=solution.iterations,
            solve_time_us=solution.solve_time_us,
            configuration=self.active,
            goal=self.goal,
            progress=progress,
            active=self.settled,
            object_pose_G=self.odometry.pose_G,
            x=x,
            problem=problem,
            grasp=health,
            warning=self.transition.warning,
            edge=() if self.hold is None else self.hold.at_edge(twist_d),
        )
        return command, diag

    def _limit_to_workspace(
        self, rollers: RollerKinematics, target: Target, elapsed_s: float
    ) -> Target:
        """The target without translations toward the workspace edge (settled, default grip).

        The grip is solved again where the object is (and ahead of the target) as it moves;
        during a transition the grip does not fall below what it was (nor the table's), and
        the solves restart from it after the switch.
        """
        if self.hold is None:
            return target
        if not self.settled:
            self.hold.reset(carry=self.effort_limits)
            return target
        self.hold.update(
            rollers,
            self.odometry.pose_G.translation,
            self.layout.pressing,
            target.twist,
            self.grip.effort(self.active, self.goal),
            elapsed_s,
        )
        return self.hold.limit(target)

    def _joint_motion(
        self, theta: np.ndarray, theta_dot: np.ndarray, elapsed_s: float
    ) -> np.ndarray:
        """The joints' displacement since the last tick, per ``elapsed_s`` [rad/s] (9).

        The estimate integrates what the joints moved, not the rates they report: the
        integral then follows the measured angles exactly (PyBullet's position-controlled
        pivots report 5 % less than they move through a V ↔ H turn; a micro servo reports
        no rate at all; a state read on two ticks counts once). Continuous joints (the
        rollers) are unwrapped. The first tick, with no angles before it, takes the rates.
        """
        last, self._last_theta_rad = self._last_theta_rad, theta.copy()
        if last is None:
            return theta_dot
        moved = theta - last
        wrap = self._continuous
        moved[wrap] = (moved[wrap] + math.pi) % (2.0 * math.pi) - math.pi
        return moved / elapsed_s

    def _judge_grasp(
        self,
        theta: np.ndarray,
        theta_dot: np.ndarray,
        effort_nm: np.ndarray | None,
        elapsed_s: float,
        moving: bool,
    ) -> GraspHealth:
        """The grasp's health from the last command, the measurement and the estimate.

        ``effort_nm``: the measured efforts (None: not measured). ``moving``: a twist is
        commanded (a yielding finger's opposite may then push the object along onto its own
        target).
        """
        problem, command = self.last_problem, self.last_command
        press = np.full(3, np.nan)
        slip = np.full(3, np.nan)
        gap = np.full(3, np.nan)
        loaded = np.zeros(3, dtype=bool)
        ctx = problem.context
        closing = problem.proximal_closing
        x = np.concatenate((theta_dot, self.odometry.twist))
        speed = np.sqrt(((ctx.rows.linear @ x) ** 2).sum(axis=1))  # per contact [m/s]
        for k, i in enumerate(ctx.fingers):
            j = PROXIMAL_IDX[i - 1]
            if command is not None:
                press[i - 1] = closing[i - 1] * (command.position_rad[j] - theta[j])
                if effort_nm is not None:  # on its target, the object still against it
                    low, high = self.settings.loaded_effort_fraction
                    pushed = closing[i - 1] * effort_nm[j]
                    loaded[i - 1] = low * command.effort[j] <= pushed < high * command.effort[j]
            if problem.layout.roles[i] in DRIVING:
                slip[i - 1] = speed[k]
            if i in problem.layout.pressing:
                gap[i - 1] = ctx.contacts.gap_m[k]
        # While one finger of an opposed pair yields under a commanded motion, the other
        # pushes the object along and may run onto its own target without losing it; during
        # a transition the pivots turn, and in its last stages the controller moves the
        # object to the goal's centre, and the fingers' targets lead or lag them: the press
        # says nothing then (PP× → VVH over processes: finger 3, which the centring rolls the
        # ball toward, retreated with 0.3° of its 1° press for 60 ms). At rest a yielding
        # finger holds its position and expects no press, and the squeezing one is judged
        # (an object thrown out by the motion is found lost as soon as the motion ends,
        # whichever finger last yielded).
        yielding = moving and self.yielding.fraction.max() >= 0.05
        judged = not yielding and self.settled  # settled: no stage of a switch runs
        expected = self._expected_press if judged else np.zeros(3)
        # The opposite pairs of last tick's contacts, as the yielding policy found them.
        opposed = self.yielding.opposed
        return self.grasp_monitor.update(press, expected, slip, elapsed_s, opposed, gap, loaded)

    def _follow_transition(self) -> None:
        """The layout of the transition's running stage; the centre hold restarts per stage."""
        t = self.transition
        if t.entered != self._entered:
            self._entered = t.entered
            self.centre_hold.reset()
            self.turn_hold.reset()
        self.layout = self.layout_for(*t.pair)

    def nominal_grasp(self, name: str) -> Grasp:
        """Configuration ``name``'s nominal grasp of this object (computed once).

        Raises:
            NoContactSolution: the configuration cannot hold this object.
        """
        grasp = self._nominal_grasps.get(name)
        if grasp is None:
            radius = getattr(self.shape, "radius_m", NOMINAL_SPHERE.radius)
            grasp = self._nominal_grasps[name] = nominal_grasp(name, radius, self.model)
        return grasp

    def nominal_centre_G(self, name: str) -> np.ndarray:
        """The centre [m] (G) of configuration ``name``'s nominal grasp of this object."""
        centre = self._nominal_centres.get(name)
        if centre is None:
            centre = self.nominal_grasp(name).object_position_G.copy()
            centre.flags.writeable = False
            self._nominal_centres[name] = centre
        return centre

    def turn_centre_G(self) -> np.ndarray:
        """Where the centre is on fingers 1 and 2's pivot axes [m] (G), for this object."""
        return self.transition.turn_centre_G()

    def planned_centre_G(self, goal: str) -> np.ndarray:
        """Where a switch to ``goal`` from here would take the centre [m] (G), by its stages."""
        return self.transition.planned_centre_G(self.active, goal, self.odometry.pose_G.translation)

    def _centre(self, target: Target, twist_d: np.ndarray, elapsed_s: float) -> Target:
        """The target the QP tracks: the centring stage's, or the user's with the hold."""
        velocity = self.transition.centre_velocity(self.odometry.pose_G.translation, elapsed_s)
        self._follow_transition()
        if velocity is not None:
            return Target(np.concatenate((velocity, np.zeros(3))), target.configuration, None)
        if self.transition.turning_fingers_1_2:
            return self._hold_turn(target, twist_d)
        return self._hold_centre(target, twist_d)

    def _hold_turn(self, target: Target, twist_d: np.ndarray) -> Target:
        """The target while fingers 1 and 2 turn: the centre held where the turn started.

        Under no-slip their pivots roll the object about the line through their two
        contacts; off the nominal size (the fingers lean) or with finger 3 turning too,
        that line misses the centre, which the turn then moves by several millimetres. The
        rollers and proximals can take much of it back, if the centre's error outweighs
        the twist's others (``turn_hold_weight``).
        """
        s = self.settings
        fix = self.turn_hold.correction(self.odometry.pose_G.translation, _ALL_LINEAR)
        weights = np.ones(6) if target.weights is None else np.array(target.weights, dtype=float)
        weights[:3] *= s.turn_hold_weight
        return Target(np.concatenate((fix, twist_d[3:])), target.configuration, weights)

    def _hold_centre(self, target: Target, twist_d: np.ndarray) -> Target:
        """The target with the centre hold's correction: at rest, outside a transition.

        A commanded motion is left to the QP and the yielding policy (held, the centre's
        correction would trade the commanded rotation of HHx's R_Y against the translation
        its estimate reads); the reference restarts when the hand comes to rest.
        """
        if self.layout.in_transition or twist_d.any():
            self.centre_hold.reset()
            return target
        fix = self.centre_hold.correction(self.odometry.pose_G.translation, held_axes(self.goal))
        if not fix.any():
            return target
        return Target(np.concatenate((fix, twist_d[3:])), target.configuration, target.weights)

    def _fit_contacts(self, rollers) -> None:
        """Move the estimated centre toward the one the measured contacts imply.

        The joints measure the object's centre along the contact normals; odometry alone
        does not see the compliance of a squeezed contact and drifts
        (:mod:`rollerctl.estimation`).
        """
        gain = self.settings.contact_fit_gain
        fingers = self.contact_fingers()
        compression_m = self._compression_m(fingers)
        if gain <= 0.0 or not fingers or compression_m is None:
            return
        try:
            centre, _ = fit_centre(
                self.shape,
                self.odometry.pose_G,
                rollers.rows(fingers),
                fingers,
                self.model.params,
                target_gap_m=-compression_m,
                iterations=self.settings.contact_fit_iterations,
            )
        except ContactError:
            return
        self.odometry.correct_position(centre, gain)

    def _compression_m(self, fingers: tuple[int, ...]) -> float | None:
        """The contacts' mean compression [m] under the grip, f_n / k (last tick's rows).

        A pressing finger pushes with its effort limit: the effort over the lever of its
        proximal at the contact (the contact point's speed per unit proximal rate, [m/rad]).
        That is the normal force where the finger closes along the normal, as in every
        nominal grasp; where it closes across it (HH× lifted onto the top of its rollers)
        the torque goes into friction and the effort over the normal's own arm, which
        vanishes there, would read centimetres of compression. The fit aims at this gap
        below zero: read as a move, a squeeze is magnified where the normals lean alike
        (in VV× moved along Y, 0.3 mm read as 1.9 mm along Y). None on the first tick of
        compliant contacts (no rows yet: the fit waits, rather than read the squeeze as a
        move).
        """
        stiffness = self.settings.contact_stiffness_n_m
        problem = self.last_problem
        if not math.isfinite(stiffness):
            return 0.0
        if problem is None:
            return None
        ctx = problem.context
        seen = [i for i in fingers if i in ctx.fingers]
        if not seen:
            return 0.0
        columns = [PROXIMAL_IDX[i - 1] for i in seen]
        levers = ctx.rows.linear[[ctx.index(i) for i in seen], :, columns]  # (K, 3) [m/rad]
        forces_n = self.effort_limits[columns] / np.sqrt((levers**2).sum(axis=1))
        return float(forces_n.sum()) / (len(forces_n) * stiffness)

    def _command(
        self,
        theta: np.ndarray,
        q_dot: np.ndarray,
        nu: np.ndarray,
        problem: QPProblem,
        elapsed_s: float,
    ) -> Command:
        s = self.settings
        reference = self.reference.advance(theta, q_dot, elapsed_s)
        pressing = problem.layout.pressing if s.preload_rad > 0.0 else ()
        before = self.yielding.fraction
        after = self.yielding.update(
            problem.context.contacts, pressing, nu, self.odometry.pose_G.translation
        )
        self.reference.reanchor(np.maximum(after - before, 0.0), theta, q_dot, elapsed_s)
        self.reference.lead(
            self.yielding.squeezing, theta, problem.proximal_closing, q_dot, elapsed_s
        )
        preload = np.zeros(3)
        preload[[i - 1 for i in pressing]] = s.preload_rad
        effort = self.effort_limits
        effort[PROXIMAL_IDX] *= 1.0 + s.yield_effort_gain * after
        self._expected_press = preload * (1.0 - after)
        return joint_command(
            reference,
            q_dot,
            self._expected_press,
            problem.proximal_closing,
            effort,
            self.model.lower_rad,
            self.model.upper_rad,
        )

    def _safe(
        self,
        theta: np.ndarray,
        status: str,
        target: Target,
        iterations: int = 0,
        grasp: GraspHealth | None = None,
    ) -> tuple[Command, Diagnostics]:
        """Zero rates, positions held (clipped to the limits), the grasp effort kept."""
        ok = theta.shape == (N_Q,) and np.isfinite(theta).all()
        hold = self.model.clip_to_limits(theta if ok else np.zeros(N_Q))
        hold = np.where(np.isfinite(hold), hold, 0.0)
        twist = np.asarray(target.twist, dtype=float) if np.shape(target.twist) == (6,) else None
        diag = Diagnostics(
            twist=np.zeros(N_NU),
            remainder=np.nan_to_num(twist) if twist is not None else np.zeros(N_NU),
            status=status,
            iterations=iterations,
            solve_time_us=0.0,
            configuration=self.active,
            goal=self.goal,
            progress=1.0 if self.settled else 0.0,
            active=self.settled,
            object_pose_G=self.odometry.pose_G,
            grasp=grasp,
            warning=self.transition.warning,
        )
        return Command(hold, np.zeros(N_Q), self.effort_limits), diag
