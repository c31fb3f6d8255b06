"""Controller and PyBullet scene in one process, in lockstep: a deterministic closed loop.

The same pieces as the processes, without the network: the controller service's
:class:`rollerctl.services.control_loop.ControlLoop`, on the simulation's clock, ticks every
``control_period_s`` on the scene's joint state as a wire message; its command goes through
the same :func:`rollerctl.sim.process.targets_from_command` as over Zenoh; the scene steps
the physics in between. The controller sees only joint states (odometry); the
ground truth only measures. Used by tests "in simulation" and for quick experiments::

    loop = Lockstep("VVV")
    trace = loop.run(np.array([0, 0, 0, 0, 0, 0.5]), duration_s=2.0)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from rollerctl.services.control_loop import ControlLoop
from rollerctl.sim.process import targets_from_command
from rollerctl.sim.scene import ObjectSpec, Scene

from rollerctl.configurations import nominal_grasp
from rollerctl.contact import Sphere
from rollerctl.control import DEFAULT_SETTINGS, Controller, ControllerSettings, Diagnostics
from rollerctl.control.drawin import resting_centre
from rollerctl.control.lifecycle import (
    HOLDING,
    OPEN,
    PICKUP_CONFIGURATION,
    GraspLifecycle,
    open_pose,
)
from rollerctl.grasp_force import uniform_grip
from rollerctl.messages import JointState
from rollerctl.model import HandModel
from rollerctl.params import JOINT_NAMES, NOMINAL_SPHERE

__all__ = ["Lockstep", "Trace"]


@dataclass
class Trace:
    """What a run did: ground truth and the controller's view, one row per tick."""

    t_s: list[float] = field(default_factory=list)
    position_G: list[np.ndarray] = field(default_factory=list)
    rotation_G: list[np.ndarray] = field(default_factory=list)
    estimate_G: list[np.ndarray] = field(default_factory=list)
    estimate_rotation_G: list[np.ndarray] = field(default_factory=list)
    twist_qp: list[np.ndarray] = field(default_factory=list)
    status: list[str] = field(default_factory=list)
    configuration: list[str] = field(default_factory=list)  # the active configuration
    settled: list[bool] = field(default_factory=list)  # goal configuration reached
    edge: list[tuple[str, ...]] = field(default_factory=list)  # axes stopped at the edge
    limited: list[str] = field(default_factory=list)  # what status/controller says is short
    #: The estimate's stated orientation uncertainty [rad] (None: orientation not known).
    orientation_uncertainty_rad: list[float | None] = field(default_factory=list)

    def average_twist(self) -> np.ndarray:
        """Average achieved twist (ground truth) [m/s, rad/s] over the run, in G."""
        dt = self.t_s[-1] - self.t_s[0]
        v = (self.position_G[-1] - self.position_G[0]) / dt
        w = pin.log3(self.rotation_G[-1] @ self.rotation_G[0].T) / dt
        return np.concatenate((v, w))

    def drift_m(self) -> float:
        """Distance [m] of the ball's centre from its start at the end of the run."""
        return float(np.linalg.norm(self.position_G[-1] - self.position_G[0]))

    def estimate_position_error_m(self) -> float:
        """Distance [m] of the estimated centre from the true one at the end of the run."""
        return float(np.linalg.norm(self.estimate_G[-1] - self.position_G[-1]))

    def estimate_orientation_error_rad(self) -> float:
        """Angle [rad] between the estimated and the true orientation at the end of the run."""
        return float(np.linalg.norm(pin.log3(self.estimate_rotation_G[-1].T @ self.rotation_G[-1])))


class Lockstep:
    """A settled grasp in PyBullet and a controller driving it tick by tick."""

    def __init__(
        self,
        mode: str = "VVV",
        radius_m: float = NOMINAL_SPHERE.radius,
        mass_kg: float = NOMINAL_SPHERE.mass_kg,
        control_period_s: float = 0.002,
        scene: Scene | None = None,
        grip_effort: float | None = None,
        friction: float = NOMINAL_SPHERE.friction,
        start: str = "grasp",
        object_at: np.ndarray | None = None,
        settings: ControllerSettings = DEFAULT_SETTINGS,
    ) -> None:
        """A settled grasp of a sphere (or the hand open beside it) and its controller.

        Args:
            mode: the configuration the hand starts in.
            radius_m: sphere radius [m] (scene and controller).
            mass_kg: sphere mass [kg] (scene and the controller's grip table).
            control_period_s: controller tick [s].
            scene: an existing scene (its object then stands for the sphere).
            grip_effort: one proximal effort [N·m] for every configuration instead of the
                grip table.
            friction: Coulomb friction of the ball on the rollers (scene and grip table).
            start: "grasp" (the ball placed in ``mode``'s nominal grasp, the controller
                holding it), "open" (the hand open, the ball on a stand at ``object_at``,
                default the nominal grasp's centre; the hand takes it with ``grasp``) or
                "table" (the hand open in HHH, the ball on a table lower than any grasp,
                at ``object_at``, default on the Z axis at
                :func:`rollerctl.control.drawin.resting_centre`; ``grasp(pickup=True)``).
            object_at: where the ball rests with ``start="open"`` or ``"table"`` [m] (G).
            settings: the controller's settings.
        """
        # The controller first: when it cannot be built (no grasp of this sphere), no
        # PyBullet client is left open.
        grasp = nominal_grasp(mode, radius_m)
        model = HandModel()
        efforts = None if grip_effort is None else uniform_grip(model, grip_effort)
        # Placed by the scene in the nominal grasp, unturned: the estimate starts knowing its
        # orientation (from an open hand it knows only the centre it finds).
        placed = pin.SE3(np.eye(3), grasp.object_position_G) if start == "grasp" else None
        controller = Controller(
            model,
            mode,
            object_pose_G=placed,
            shape=Sphere(radius_m),
            object_mass_kg=mass_kg,
            friction=friction,
            effort_limits=efforts,
            settings=settings,
        )
        self.scene = scene or Scene(ObjectSpec.sphere(radius_m, mass_kg, friction))
        lifecycle = GraspLifecycle(model, state=HOLDING, configuration_name=mode)
        if start == "open":
            lifecycle.state = OPEN
            at = grasp.object_position_G if object_at is None else np.asarray(object_at)
            q_open = open_pose(model, grasp.q, mode, radius_m)
            self.scene.place_on_stand(dict(zip(JOINT_NAMES, q_open, strict=True)), at)
        elif start == "table":
            lifecycle.state = OPEN
            at = resting_centre(model, radius_m) if object_at is None else np.asarray(object_at)
            hhh = nominal_grasp(PICKUP_CONFIGURATION, radius_m, model)
            q_open = open_pose(model, hhh.q, PICKUP_CONFIGURATION, radius_m)
            self.scene.place_on_table(dict(zip(JOINT_NAMES, q_open, strict=True)), at)
        elif start == "grasp":
            self.scene.close_on_object(grasp.q_by_name, grasp.object_position_G)
        else:
            raise ValueError(f"start {start!r}: expected 'grasp', 'open' or 'table'")
        self.dt_s = control_period_s
        self.substeps = max(1, round(control_period_s / self.scene.timestep_s))
        self.loop = ControlLoop(
            controller,
            control_period_s,
            clock=lambda: self.scene.time_s,
            lifecycle=lifecycle,
        )
        self.last: Diagnostics | None = None

    @property
    def controller(self) -> Controller:
        """The loop's controller."""
        return self.loop.controller

    @property
    def mode(self) -> str:
        """The goal configuration."""
        return self.loop.goal

    @mode.setter
    def mode(self, name: str) -> None:
        self.loop.set_mode(name)

    def tick(self, twist_G: np.ndarray) -> Diagnostics | None:
        """One control tick followed by the physics steps of one control period."""
        js = self.scene.joint_state()
        now = self.scene.time_s
        state = JointState(
            name=list(JOINT_NAMES),
            position=js.position_rad.tolist(),
            velocity=js.velocity_rad_s.tolist(),
            effort=js.effort.tolist(),
            stamp=now,
        )
        out = self.loop.tick(state, now, np.asarray(twist_G, dtype=float), now)
        if out.command is not None:
            self.scene.command(targets_from_command(out.command), now)
        self.scene.step(self.substeps)
        self.last = out.diagnostics
        return out.diagnostics

    def run(self, twist_G: np.ndarray, duration_s: float, mode: str | None = None) -> Trace:
        """Hold ``twist_G`` for ``duration_s`` (in ``mode`` if given); the trace of it."""
        if mode is not None:
            self.mode = mode
        trace = Trace()
        for _ in range(max(1, round(duration_s / self.dt_s))):
            diag = self.tick(twist_G)
            o = self.scene.object_state()
            x, y, z, w = o.orientation_xyzw
            trace.t_s.append(self.scene.time_s)
            trace.position_G.append(np.array(o.position_m))
            trace.rotation_G.append(pin.Quaternion(w, x, y, z).normalized().matrix())
            pose = self.controller.object_pose_G
            trace.estimate_G.append(pose.translation.copy())
            trace.estimate_rotation_G.append(pose.rotation.copy())
            trace.twist_qp.append(diag.twist.copy() if diag is not None else np.zeros(6))
            trace.status.append(diag.status if diag is not None else "no command")
            trace.configuration.append(self.controller.active)
            trace.settled.append(self.controller.settled)
            trace.edge.append(diag.edge if diag is not None else ())
            trace.limited.append(self.loop.stats.limited)
            trace.orientation_uncertainty_rad.append(self.controller.orientation_uncertainty_rad)
        return trace
