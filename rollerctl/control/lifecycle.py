"""The grasp's lifecycle: open, closing, holding, releasing — the hand takes an object.

- **open**: the proximals at the open pose, the pivots where the configuration to grasp in
  wants them, the rollers stopped. Nothing is held; twists are refused.
- **closing** (:meth:`GraspLifecycle.close`): the used fingers' proximals close at
  ``close_rate_rad_s`` with the low ``close_effort_nm`` toward the configuration's nominal
  grasp and beyond it (``overshoot_rad``). A finger is on the object when its proximal
  stands ``contact_lag_rad`` behind its target and has stopped (the current limit holds it
  against the object) for ``contact_time_s``: its target then stays a preload ahead of the
  measured angle. Every used finger on the object: the object's
  centre is fitted to the contact angles (:func:`rollerctl.estimation.fit_centre_to_contacts`),
  and the hand holds. A finger whose target reaches the end of the close without meeting
  anything means no object there: the hand opens again and says so.
- **holding**: the controller runs (its estimate starts at the fitted centre, orientation
  unknown); twists and modes are accepted.
- **releasing** (:meth:`GraspLifecycle.release`): the rollers stop and the proximals open at
  ``close_rate_rad_s`` to the open pose; then **open**.

A pick-up (:meth:`GraspLifecycle.pickup`, the draw-in of the paper's Fig. 8,
:mod:`rollerctl.control.drawin`) takes a ball resting lower than any grasp holds it, on
a table: **closing** fingers 1 and 2 with H rollers (finger 3 stays open) until both stop
on the ball, its centre fitted to their contact angles; **drawing**: their rollers turn so
that the contact surfaces move up and lift the ball, the proximals following it (their
targets touch the ball at its centre estimated each tick, ``lead_m`` above, plus the
preload, at ``squeeze_effort_nm``), until the centre reaches the HHH grasp's height; then
**closing** finger 3 (its H roller under the ball, at ``support_effort_nm``) while 1 and 2
hold the angles that touch the ball plus the preload, and the three-finger fit ends in
**holding** in HHH. Not at that height within ``timeout_s``, a finger pressing on nothing
(the ball lost) or the fit no longer matching the ball: refused, the hand opens.

The lifecycle commands the joints itself outside **holding** (:meth:`GraspLifecycle.targets`):
positions, zero roller rates (the draw-in's while drawing) and the close effort. Pure: the
loop gives it the measured angles and the elapsed time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rollerctl.configurations import configuration, nominal_grasp
from rollerctl.contact import ObjectShape, Sphere, contacts
from rollerctl.control.drawin import (
    DRAWING_FINGERS,
    DrawInSettings,
    rise_rate_m_s,
    touching_proximals,
    upward_surface_rate,
)
from rollerctl.control.interface import Command
from rollerctl.estimation import fit_centre_to_contacts
from rollerctl.exceptions import ContactError
from rollerctl.model import PIVOT_IDX, PROXIMAL_IDX, ROLLER_IDX, HandModel
from rollerctl.params import FINGERS, NOMINAL_SPHERE

__all__ = [
    "CLOSING",
    "DRAWING",
    "HOLDING",
    "OPEN",
    "PICKUP_CONFIGURATION",
    "RELEASING",
    "GraspLifecycle",
    "LifecycleSettings",
    "open_pose",
]

OPEN, CLOSING, DRAWING, HOLDING, RELEASING = "open", "closing", "drawing", "holding", "releasing"
#: The grasp a pick-up ends in: the ball on the H rollers of fingers 1 and 2, finger 3 under it.
PICKUP_CONFIGURATION = "HHH"
# The drawing fingers' rows (per-finger arrays) and joint indices (9-vectors).
_DRAW_ROWS = [i - 1 for i in DRAWING_FINGERS]
_DRAW_PROXIMALS = [PROXIMAL_IDX[k] for k in _DRAW_ROWS]
_DRAW_ROLLERS = [ROLLER_IDX[k] for k in _DRAW_ROWS]


@dataclass(frozen=True)
class LifecycleSettings:
    """Speeds, efforts and thresholds of closing and releasing."""

    open_proximal_rad: float = math.radians(-25.0)  # the open pose's proximal angle
    close_rate_rad_s: float = math.radians(20.0)  # proximal targets close (and open) this fast
    close_effort_nm: float = 0.15  # the proximals' current limit while closing [N·m]
    overshoot_rad: float = math.radians(12.0)  # how far past the nominal grasp a close goes
    contact_lag_rad: float = math.radians(1.5)  # a proximal this far behind its target ...
    stall_rate_rad_s: float = math.radians(2.0)  # ... and slower than this: blocked
    preload_rad: float = math.radians(1.0)  # a blocked finger's target ahead of its angle
    contact_time_s: float = 0.1  # ... for this long: on the object
    found_gap_m: float = 2e-3  # a finger farther than this from the found object: refused
    settle_s: float = 0.2  # every finger on the object this long before holding
    open_tolerance_rad: float = math.radians(1.0)  # the open pose reached within this


def open_pose(
    model: HandModel,
    theta: np.ndarray,
    configuration_name: str,
    radius_m: float = NOMINAL_SPHERE.radius,
    open_proximal_rad: float = LifecycleSettings.open_proximal_rad,
) -> np.ndarray:
    """The open pose [rad] (9): proximals open, pivots at the configuration's grasp.

    The rollers stay where ``theta`` has them.
    """
    grasp = nominal_grasp(configuration_name, radius_m, model)
    pose = np.array(theta, dtype=float)
    pose[PROXIMAL_IDX] = open_proximal_rad
    pose[PIVOT_IDX] = grasp.q[PIVOT_IDX]
    return model.clip_to_limits(pose)


class GraspLifecycle:
    """The lifecycle of one hand's grasp (:data:`OPEN`, :data:`CLOSING`, ... ).

    Args:
        model: the hand model (for the pre-grasp and the contact fit).
        settings: speeds, efforts and thresholds.
        drawin: speeds and limits of a pick-up's draw-in.
        state: the state it starts in (``holding``: a grasp assumed, as the sim's default
            start; ``open``: the hand takes the object itself).
        configuration_name: the configuration of the grasp (held, or to close in).
    """

    def __init__(
        self,
        model: HandModel,
        settings: LifecycleSettings | None = None,
        state: str = HOLDING,
        configuration_name: str = "VVV",
        drawin: DrawInSettings | None = None,
    ) -> None:
        self.model = model
        self.settings = settings or LifecycleSettings()
        self.drawin = drawin or DrawInSettings()
        self.state = state
        self.configuration = configuration_name
        self.shape: ObjectShape = Sphere(NOMINAL_SPHERE.radius)
        #: Why the last close or release ended as it did (empty while it runs).
        self.reason = ""
        #: The joints' position targets [rad] (None until the first measurement: held there).
        self._targets: np.ndarray | None = None
        self._goal = np.zeros(len(model.lower_rad))  # where closing or opening ends
        self._fingers: tuple[int, ...] = ()
        self._blocked_s = np.zeros(len(FINGERS))
        self._sign = np.ones(len(FINGERS))  # +1: raising the proximal closes the finger
        self._settled_s = 0.0
        self._last_theta: np.ndarray | None = None
        #: The object's pose found by the last close (None: none found yet).
        self.found_pose_G: pin.SE3 | None = None
        self._roller_rad_s = np.zeros(len(model.lower_rad))  # roller rates (drawing only)
        self.pickup_active = False  # a pick-up runs (its closes and its draw-in)
        #: The ball's centre estimated while drawing (None: not drawing) [m] (G).
        self.drawing_pose_G: pin.SE3 | None = None
        self._drawing_s = 0.0
        self._lost_s = 0.0
        self._touch_rad = np.zeros(len(DRAWING_FINGERS))  # proximals touching the ball
        self._draw_goal_z_m = 0.0

    @property
    def measured_rad(self) -> np.ndarray | None:
        """The joint angles of the last update (None before the first)."""
        return self._last_theta

    @property
    def holding(self) -> bool:
        """Whether the controller has the object (twists and modes accepted)."""
        return self.state == HOLDING

    def open_pose(self, theta: np.ndarray, configuration_name: str) -> np.ndarray:
        """:func:`open_pose` with this lifecycle's model, object and settings."""
        return open_pose(
            self.model, theta, configuration_name, self._radius(), self.settings.open_proximal_rad
        )

    def _radius(self) -> float:
        return float(getattr(self.shape, "radius_m", NOMINAL_SPHERE.radius))

    def open(self, theta: np.ndarray, configuration_name: str | None = None) -> None:
        """Open the hand (from any state): the proximals to the open pose."""
        self.configuration = configuration_name or self.configuration
        self._goal = self.open_pose(theta, self.configuration)
        self._targets = np.array(theta, dtype=float)
        self._targets[PIVOT_IDX] = self._goal[PIVOT_IDX]
        self._roller_rad_s[:] = 0.0
        self.pickup_active = False
        self.drawing_pose_G = None
        self.state, self.reason = RELEASING, ""

    def release(self, theta: np.ndarray) -> None:
        """Let go: the rollers stop and the proximals open (then the hand is open)."""
        self.open(theta)

    def close(self, theta: np.ndarray, configuration_name: str, shape: ObjectShape) -> None:
        """Close the used fingers of ``configuration_name`` on an object of ``shape``."""
        self.pickup_active = False
        self._close(theta, configuration_name, shape, configuration(configuration_name).used)

    def pickup(self, theta: np.ndarray, shape: ObjectShape) -> None:
        """Pick up a ball of ``shape`` resting below the grasp: close 1 and 2, draw it in."""
        self.pickup_active = True
        self._close(theta, PICKUP_CONFIGURATION, shape, DRAWING_FINGERS)

    def _close(
        self,
        theta: np.ndarray,
        configuration_name: str,
        shape: ObjectShape,
        fingers: tuple[int, ...],
    ) -> None:
        """Close ``fingers`` toward ``configuration_name``'s grasp (and past it)."""
        self.configuration, self.shape = configuration_name, shape
        grasp = nominal_grasp(configuration_name, self._radius(), self.model)
        self._fingers = fingers
        goal = self.open_pose(theta, configuration_name)
        for i in self._fingers:
            j = PROXIMAL_IDX[i - 1]
            self._sign[i - 1] = self._closing_sign(grasp.q, i)
            goal[j] = grasp.q[j] + self.settings.overshoot_rad * self._sign[i - 1]
        self._goal = self.model.clip_to_limits(goal)
        self._targets = np.array(theta, dtype=float)
        self._targets[PIVOT_IDX] = self._goal[PIVOT_IDX]
        self._blocked_s[:] = 0.0
        self._settled_s = 0.0
        self._roller_rad_s[:] = 0.0
        self.found_pose_G = self.drawing_pose_G = None
        self.state, self.reason = CLOSING, ""

    def _closing_sign(self, grasp_q: np.ndarray, finger: int) -> float:
        """+1 if raising the proximal of ``finger`` closes it on the object, −1 if not."""
        j = PROXIMAL_IDX[finger - 1]
        return 1.0 if grasp_q[j] >= self.settings.open_proximal_rad else -1.0

    def update(self, theta: np.ndarray, theta_dot: np.ndarray, elapsed_s: float) -> None:
        """Advance closing or releasing by ``elapsed_s`` for the measured angles and rates.

        A finger's stop is read from its measured rate, not from successive angles: a state
        read on two ticks (a late sample) would look like a stopped finger.
        """
        if self._targets is None:  # open from the start: held where the joints are
            self._targets = np.array(theta, dtype=float)
        self._last_theta = np.array(theta, dtype=float)
        if self.state == CLOSING:
            self._close_step(theta, np.asarray(theta_dot, dtype=float), elapsed_s)
        elif self.state == DRAWING:
            self._draw_step(theta, np.asarray(theta_dot, dtype=float), elapsed_s)
        elif self.state == RELEASING:
            self._open_step(theta, elapsed_s)

    def _slew(self, index: np.ndarray, elapsed_s: float) -> None:
        """Move the targets ``index`` toward the goal at the close rate."""
        step = self.settings.close_rate_rad_s * elapsed_s
        delta = self._goal[index] - self._targets[index]
        self._targets[index] += np.clip(delta, -step, step)

    def _open_step(self, theta: np.ndarray, elapsed_s: float) -> None:
        self._slew(PROXIMAL_IDX, elapsed_s)
        error = np.abs(theta[PROXIMAL_IDX] - self._goal[PROXIMAL_IDX]).max()
        if error <= self.settings.open_tolerance_rad:
            self.state = OPEN

    def _close_step(self, theta: np.ndarray, rate: np.ndarray, elapsed_s: float) -> None:
        s = self.settings
        on = []
        for i in self._fingers:
            k, j = i - 1, PROXIMAL_IDX[i - 1]
            sign = self._sign[k]
            lag = sign * (self._targets[j] - theta[j])
            if lag >= s.contact_lag_rad and abs(rate[j]) < s.stall_rate_rad_s:
                self._blocked_s[k] += elapsed_s
            elif self._blocked_s[k] < s.contact_time_s:
                self._blocked_s[k] = 0.0
            if self._blocked_s[k] >= s.contact_time_s:  # on the object: press, stop closing
                self._targets[j] = theta[j] + sign * s.preload_rad
                on.append(i)
            else:
                self._slew(np.array([j]), elapsed_s)
                if abs(self._goal[j] - theta[j]) <= s.open_tolerance_rad:
                    self._refuse(theta, f"finger {i} closed to the end without meeting an object")
                    return
        self._settled_s = self._settled_s + elapsed_s if len(on) == len(self._fingers) else 0.0
        if self._settled_s >= s.settle_s:
            if self.pickup_active and self._fingers == DRAWING_FINGERS:
                self._start_drawing(theta)
            else:
                self._fingers = configuration(self.configuration).used
                self._found(theta)

    def _fit(self, theta: np.ndarray, start: pin.SE3) -> tuple[pin.SE3, np.ndarray] | None:
        """The centre fitted to the used fingers' contact angles and their gaps [m].

        None: a finger is not on the fitted object; refused, the hand opens.
        """
        s = self.settings
        pose, _ = fit_centre_to_contacts(
            self.model, theta, self.shape, start, self._fingers, iterations=8, clear_m=math.inf
        )
        found = contacts(self.model, theta, self.shape, pose, self._fingers)
        gaps = np.array([found[i].gap_m for i in self._fingers])
        far = [i for i, g in zip(self._fingers, gaps, strict=True) if abs(g) > s.found_gap_m]
        if far:  # stopped by something other than the object the fingers should meet
            worst = float(np.abs(gaps).max())
            self._refuse(
                theta,
                f"finger {far[0]} stopped {1e3 * worst:.1f} mm from the object the others "
                "touch (something else blocks it, or no object of this size)",
            )
            return None
        return pose, gaps

    def _found(self, theta: np.ndarray) -> None:
        """Every used finger on the object: its centre from the contact angles; holding."""
        guess = nominal_grasp(self.configuration, self._radius(), self.model)
        start = pin.SE3(np.eye(3), guess.object_position_G.copy())
        if self.drawing_pose_G is not None:  # a pick-up: from where the draw-in left it
            start = self.drawing_pose_G
        fitted = self._fit(theta, start)
        if fitted is None:
            return
        pose, gaps = fitted
        self.found_pose_G = pose
        self.pickup_active = False
        self.state = HOLDING
        self.reason = (
            f"holding in {self.configuration}: centre found "
            f"{1e3 * np.linalg.norm(pose.translation - guess.object_position_G):.1f} mm from the "
            f"nominal grasp's (gaps {np.array2string(1e3 * gaps, precision=2)} mm)"
        )

    def _refuse(self, theta: np.ndarray, why: str) -> None:
        """A close that found nothing: open again, with the reason."""
        what = "pick-up" if self.pickup_active else "close"
        self.open(theta)
        self.reason = f"{what} refused: {why}"

    # ------------------------------------------------------------------ draw-in
    def _start_drawing(self, theta: np.ndarray) -> None:
        """Fingers 1 and 2 on the ball: its centre from their contacts; the rollers turn."""
        grasp = nominal_grasp(self.configuration, self._radius(), self.model)
        # The fit's start: below the rollers' line (contacts 30° above the centre), where a
        # ball on a table is; the same contact angles fit a ball above the line too.
        self.model.update(theta)
        line_m = self.model.roller_kinematics().rows(DRAWING_FINGERS).centres_G[:, 2].mean()
        below_m = 0.5 * (self._radius() + self.model.params.roller_radius)
        start = pin.SE3(np.eye(3), np.array([0.0, 0.0, line_m - below_m]))
        fitted = self._fit(theta, start)
        if fitted is None:
            return
        pose = fitted[0]
        self.drawing_pose_G = pose
        self._draw_goal_z_m = float(grasp.object_position_G[2])
        self._touch_rad = theta[_DRAW_PROXIMALS].copy()
        self._drawing_s = self._lost_s = 0.0
        self.state = DRAWING
        self.reason = (
            f"drawing in from {1e3 * pose.translation[2]:.1f} mm to "
            f"{1e3 * self._draw_goal_z_m:.1f} mm"
        )

    def _draw_step(self, theta: np.ndarray, rate: np.ndarray, elapsed_s: float) -> None:
        """The rollers lift the ball; the proximals follow its estimated centre."""
        d, s, model, shape = self.drawin, self.settings, self.model, self.shape
        fingers, sign = DRAWING_FINGERS, self._sign[_DRAW_ROWS]
        self._drawing_s += elapsed_s
        lag = sign * (self._targets[_DRAW_PROXIMALS] - theta[_DRAW_PROXIMALS])
        self._lost_s = self._lost_s + elapsed_s if lag.min() < d.lost_lag_rad else 0.0
        pose = self.drawing_pose_G
        try:
            # Predicted: the ball rises with the rollers' surfaces (the contacts then correct
            # the height where they see it: not near the rollers' line, where they are level).
            # (the model is updated at theta once, here; the fit and the contacts reuse it)
            up = upward_surface_rate(model, theta, shape, pose, fingers)
            rise_m_s = rise_rate_m_s(up, rate[_DRAW_ROLLERS], model.params.roller_radius)
            rise = rise_m_s * elapsed_s
            predicted = pin.SE3(pose.rotation, pose.translation + np.array([0.0, 0.0, rise]))
            pose, gaps = fit_centre_to_contacts(
                model,
                theta,
                shape,
                predicted,
                fingers,
                iterations=2,
                clear_m=math.inf,
                update=False,
            )
            found = contacts(model, theta, shape, pose, fingers, update=False)
            if min(abs(found[i].normal_G[2]) for i in fingers) < d.fit_height_sin:
                # near the rollers' line the contacts' compression, over a small vertical
                # normal, would put the height millimetres off: the prediction's
                pose = pin.SE3(
                    pose.rotation, np.append(pose.translation[:2], predicted.translation[2])
                )
        except ContactError as error:  # no contact geometry for this estimate: not the ball
            self._refuse(theta, f"the ball was lost while drawing it in ({error})")
            return
        self.drawing_pose_G = pose
        z = float(pose.translation[2])
        where = f"at {1e3 * z:.1f} mm, the grasp's {1e3 * self._draw_goal_z_m:.1f} mm"
        if self._lost_s >= d.lost_time_s or np.abs(gaps).max() > s.found_gap_m:
            self._refuse(theta, f"the ball was lost while drawing it in ({where})")
            return
        if z >= self._draw_goal_z_m:
            self._close_third(theta)
            return
        if self._drawing_s > d.timeout_s:
            self._refuse(theta, f"the ball was not drawn in within {d.timeout_s:g} s ({where})")
            return
        self._roller_rad_s[_DRAW_ROLLERS] = d.roller_rate_rad_s * np.sign(up)
        ahead = pin.SE3(pose.rotation, pose.translation + np.array([0.0, 0.0, d.lead_m]))
        work = np.array(theta, dtype=float)
        work[_DRAW_PROXIMALS] = self._touch_rad
        self._touch_rad = touching_proximals(model, work, shape, ahead, fingers)
        self._targets[_DRAW_PROXIMALS] = self._touch_rad + s.preload_rad * sign

    def _close_third(self, theta: np.ndarray) -> None:
        """The ball at the grasp's height: rollers stopped, finger 3 closes under it.

        Fingers 1 and 2 hold the angles that touch the drawn-in ball at its centre plus the
        preload, in position. Not 2 mm above it (the lead): the ball rests on their rollers
        with the contacts below its centre, and a squeeze from there pushes it up out of
        them once μ < tan 27° (0.51). Not without the preload either: along their rollers it
        rolls freely, away from finger 3. Not following by touch: between two equal
        squeezes finger 3 walks it sideways.
        """
        pose = self.drawing_pose_G
        work = np.array(theta, dtype=float)
        for _ in range(3):  # from the angles touching 2 mm above (the lead) to the centre
            work[_DRAW_PROXIMALS] = touching_proximals(
                self.model, work, self.shape, pose, DRAWING_FINGERS
            )
        third = tuple(i for i in configuration(self.configuration).used if i not in DRAWING_FINGERS)
        self._close(theta, self.configuration, self.shape, third)
        self.drawing_pose_G = pose
        self._targets[_DRAW_PROXIMALS] = (
            work[_DRAW_PROXIMALS] + self.settings.preload_rad * self._sign[_DRAW_ROWS]
        )
        self.reason = f"drawn in to {1e3 * pose.translation[2]:.1f} mm: closing finger 3"

    def targets(self) -> Command:
        """The joints' command outside holding.

        Rollers stopped (turning while drawing in); pivots and proximals at their targets;
        the proximals' effort the close effort (never the grip; while drawing, fingers 1 and
        2 the draw-in's squeeze, and finger 3 closing under the ball its support effort),
        the others their limits.
        """
        if self._targets is None:
            raise RuntimeError("GraspLifecycle.targets before the first update")
        efforts = self.model.effort_limit.copy()
        efforts[PROXIMAL_IDX] = self.settings.close_effort_nm
        if self.state == DRAWING:
            efforts[_DRAW_PROXIMALS] = self.drawin.squeeze_effort_nm
        if self.pickup_active and self._fingers != DRAWING_FINGERS:  # finger 3 under the ball
            for i in self._fingers:
                efforts[PROXIMAL_IDX[i - 1]] = self.drawin.support_effort_nm
        return Command(self._targets.copy(), self._roller_rad_s.copy(), efforts)
