"""The PyBullet world of ``rollerctl sim``: the hand, one object, contacts, actuation.

The hand is ``urdf/roller_grasper.urdf`` (the file Pinocchio loads too), a fixed base whose
link frame is the palm frame G: PyBullet's world frame *is* G, Z_G up, gravity -9.81 m/s²
along Z_G. Only the rollers and the palm collide (that is the URDF's choice).

Actuation is the real hand's (``docs/sim.md``):

- proximal A_i: ``POSITION_CONTROL`` with ``force`` = the commanded effort, clipped to the
  XM430's stall torque. A target pressed past the contact saturates the motor: this
  current-limited position mode is what squeezes the object.
- pivot B_i: ``POSITION_CONTROL`` with the servo's torque (a hobby servo has no current
  limit; a commanded effort is ignored).
- roller C_i: ``VELOCITY_CONTROL`` with the gearmotor's stall torque as the force limit.

Every target is clipped to the joint's limits (position, velocity, effort) of
:func:`rollerctl.params.limits_of`: no command drives a joint beyond them.

Contact parameters (neoprene O-rings on the rollers, rubber object; the reasoning, with
numbers, is in ``docs/sim.md``). Bullet combines two bodies' coefficients as
``mu = mu_0 mu_1`` (lateral) and ``s = s_0 mu_1 + s_1 mu_0`` (spinning, rolling), stiffness in
series and damping summed. The neoprene is the reference surface (lateral friction 1.0,
the only compliant body); the object carries the pair's Coulomb coefficient, so the combined
lateral friction is the object's ``friction`` (0.8 for the nominal ball). The roller's
spinning and rolling coefficients are divided by the object's friction so that the
*combined* values are the ones of :class:`ContactParams`:

- torsional (soft-finger) friction 1.5 mm: for a contact patch of radius a the torsional
  limit is about (3π/16)·μ·a·N (Hertz pressure); a ≈ 2-3 mm for a 60 mm ball on a 25 mm
  neoprene roller at a few newtons. This is what transmits PPx's R_X (pivot spin about the
  contact normal).
- rolling friction 50 µm: rolling-resistance coefficient ~0.005 of rubber times the
  effective radius (~9 mm): small, the rollers roll the object freely.
- contact stiffness 1e4 N/m, damping 20 N·s/m: the secant stiffness of a Hertz contact on
  neoprene (E ≈ 3 MPa) at ~3 N is ~7e3 N/m (0.4 mm indentation); the damping is about
  critical for the 50 g ball on that spring (2·sqrt(k·m) ≈ 45 N·s/m), lowered to keep
  Bullet's ERP (k·dt / (k·dt + d) ≈ 0.33 at dt = 1 ms) in its stable range.

Objects are built by :data:`OBJECT_BUILDERS` (sphere; box and cylinder plug in the same way).
"""

from __future__ import annotations

import ctypes
import importlib
import math
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import ModuleType

import numpy as np

from rollerctl.actuation_limits import SlewLimiter, clamp_effort
from rollerctl.exceptions import NoDisplay
from rollerctl.params import JOINT_NAMES, NOMINAL_SPHERE, limits_of
from rollerctl.urdf import URDF_PATH

__all__ = [
    "COMMAND_TIMEOUT_S",
    "CONTACT_SEARCH_M",
    "DEFAULT_SQUEEZE_EFFORT",
    "DEFAULT_SQUEEZE_RAD",
    "GRAVITY_M_S2",
    "OBJECT_BUILDERS",
    "SETTLE_S",
    "SOLVER_ITERATIONS",
    "TIMESTEP_S",
    "ContactParams",
    "ContactSample",
    "JointSample",
    "JointTargets",
    "ObjectSample",
    "ObjectSpec",
    "Scene",
]


@contextmanager
def _c_output_to(target_fd: int, fds: tuple[int, ...] = (1,)) -> Iterator[None]:
    """Send what C code prints on the descriptors ``fds`` to ``target_fd`` meanwhile."""
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(fd) for fd in fds]
    try:
        for fd in fds:
            os.dup2(target_fd, fd)
        yield
    finally:
        libc.fflush(None)  # C stdio buffers what it prints when the descriptor is a pipe
        for fd, kept in zip(fds, saved, strict=True):
            os.dup2(kept, fd)
            os.close(kept)


def _import_pybullet() -> ModuleType:
    """``import pybullet`` without the build banner it prints on import.

    So a user error that stops ``rollerctl sim`` before any simulation stays one line.
    """
    with open(os.devnull, "wb") as devnull, _c_output_to(devnull.fileno(), (1, 2)):
        return importlib.import_module("pybullet")


pybullet = _import_pybullet()


GRAVITY_M_S2 = 9.81
TIMESTEP_S = 1e-3  # 1 kHz physics
SOLVER_ITERATIONS = 100

# Default proximal force limit while the sim holds its initial grasp (before any command):
# 0.3 N·m over a ~0.09 m finger is ~3 N normal force per contact, ~6x the 0.49 N weight of
# the nominal ball over 3 contacts with μ = 0.8, at 7 % of the XM430's stall torque.
DEFAULT_SQUEEZE_EFFORT = 0.3  # [N·m]
# Proximal targets pressed this far past the contact. 1.5° is ~2.4 mm at the roller: against
# an opposing finger (VVx, VVV, ...) the neoprene would need ~24 N to give way that far, so
# the motor saturates at its effort (the squeeze); a ball resting on H rollers (HHx, HHH)
# is only lifted by that much.
DEFAULT_SQUEEZE_RAD = math.radians(1.5)
SETTLE_S = 0.6  # [s] sim time to settle the grasp before the sim reports ready
CONTACT_SEARCH_M = 0.003  # [m] a roller this close to the object is in the grasp
STAND_RADIUS_M = 0.015  # [m] the stand's pins around the object's axis (place_on_stand)
STAND_PIN_RADIUS_M = 0.0015  # [m]
STAND_HELD_S = 0.3  # [s] two rollers pressing this long: the object is held, the stand steps back
STAND_DROP_M = 0.01  # [m] how far: clear of the demo's motions (Fig. 5's −Δz needs 8 mm)
STAND_SPEED_M_S = 0.05  # [m/s]
TABLE_HALF_WIDTH_M = 0.02  # [m] the table's top around the object's axis (place_on_table)
COMMAND_TIMEOUT_S = 0.1  # [s] older joint commands are stale: rollers stop, joints hold


@dataclass(frozen=True)
class ContactParams:
    """Combined (roller-object) contact parameters; see the module docstring."""

    neoprene_lateral_friction: float = 1.0  # [-] reference surface; pair μ = object's
    torsional_friction_m: float = NOMINAL_SPHERE.torsional_friction_m  # [m] combined spinning
    rolling_friction_m: float = 5e-5  # [m] combined rolling friction
    stiffness_n_m: float = NOMINAL_SPHERE.contact_stiffness_n_m  # [N/m] neoprene layer
    damping_n_s_m: float = 20.0  # [N·s/m]


@dataclass(frozen=True)
class ObjectSpec:
    """The manipulated object: a shape, its dimensions [m], mass [kg] and pair friction.

    ``dimensions_m``: ``(radius,)`` for a sphere, half extents ``(hx, hy, hz)`` for a box,
    ``(radius, length)`` for a cylinder (axis along its local Z).
    """

    shape: str = "sphere"
    dimensions_m: tuple[float, ...] = (NOMINAL_SPHERE.radius,)
    mass_kg: float = NOMINAL_SPHERE.mass_kg
    friction: float = NOMINAL_SPHERE.friction
    rgba: tuple[float, float, float, float] = (0.85, 0.2, 0.15, 1.0)

    @staticmethod
    def sphere(
        radius_m: float = NOMINAL_SPHERE.radius,
        mass_kg: float = NOMINAL_SPHERE.mass_kg,
        friction: float = NOMINAL_SPHERE.friction,
    ) -> ObjectSpec:
        """A solid sphere (the nominal ball by default)."""
        return ObjectSpec("sphere", (float(radius_m),), float(mass_kg), float(friction))


def _sphere_shapes(spec: ObjectSpec, client: int) -> tuple[int, int]:
    (radius,) = spec.dimensions_m
    col = pybullet.createCollisionShape(pybullet.GEOM_SPHERE, radius=radius, physicsClientId=client)
    vis = pybullet.createVisualShape(
        pybullet.GEOM_SPHERE, radius=radius, rgbaColor=spec.rgba, physicsClientId=client
    )
    return col, vis


def _box_shapes(spec: ObjectSpec, client: int) -> tuple[int, int]:
    half = list(spec.dimensions_m)
    col = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half, physicsClientId=client)
    vis = pybullet.createVisualShape(
        pybullet.GEOM_BOX, halfExtents=half, rgbaColor=spec.rgba, physicsClientId=client
    )
    return col, vis


def _cylinder_shapes(spec: ObjectSpec, client: int) -> tuple[int, int]:
    radius, length = spec.dimensions_m
    col = pybullet.createCollisionShape(
        pybullet.GEOM_CYLINDER, radius=radius, height=length, physicsClientId=client
    )
    vis = pybullet.createVisualShape(
        pybullet.GEOM_CYLINDER,
        radius=radius,
        length=length,
        rgbaColor=spec.rgba,
        physicsClientId=client,
    )
    return col, vis


# shape name -> (spec, client) -> (collision shape id, visual shape id)
OBJECT_BUILDERS: dict[str, Callable[[ObjectSpec, int], tuple[int, int]]] = {
    "sphere": _sphere_shapes,
    "box": _box_shapes,
    "cylinder": _cylinder_shapes,
}


@dataclass
class JointTargets:
    """Targets of the nine joints, by name: position [rad], velocity [rad/s], effort [N·m]."""

    position_rad: dict[str, float] = field(default_factory=dict)
    velocity_rad_s: dict[str, float] = field(default_factory=dict)
    effort: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class JointSample:
    """Joint state in :data:`JOINT_NAMES` order: positions, velocities, applied efforts."""

    position_rad: np.ndarray
    velocity_rad_s: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True)
class ObjectSample:
    """Object pose and twist in G: centre of mass, x-y-z-w quaternion, linear and angular."""

    position_m: np.ndarray
    orientation_xyzw: np.ndarray
    linear_m_s: np.ndarray
    angular_rad_s: np.ndarray


@dataclass(frozen=True)
class ContactSample:
    """One roller-object contact point: finger, point on the roller and normal in G."""

    finger: int
    position_on_roller_m: np.ndarray
    normal_G: np.ndarray  # from the object toward the roller (PyBullet: B -> A)
    normal_force_n: float
    distance_m: float


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class Scene:
    """The hand, one object and the actuation of the real joints, in one PyBullet client.

    Args:
        obj: The object to create.
        contact: Contact parameters (combined roller-object values).
        gui: Open PyBullet's GUI instead of DIRECT.
        timestep_s: Physics timestep (≤ 1 ms).

    Raises:
        NoDisplay: ``gui`` without a display.
    """

    def __init__(
        self,
        obj: ObjectSpec | None = None,
        contact: ContactParams | None = None,
        gui: bool = False,
        timestep_s: float = TIMESTEP_S,
    ) -> None:
        if obj is None:
            obj = ObjectSpec.sphere()
        if obj.shape not in OBJECT_BUILDERS:
            raise ValueError(
                f"unknown object shape {obj.shape!r}; expected one of {sorted(OBJECT_BUILDERS)}"
            )
        self.obj = obj
        self.contact = ContactParams() if contact is None else contact
        self.timestep_s = float(timestep_s)
        self.time_s = 0.0
        if gui and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            # PyBullet's GUI would exit the whole process from C ("cannot connect to X server").
            raise NoDisplay("--gui needs a display (DISPLAY is not set): run headless without it")
        with _c_output_to(2):  # what PyBullet prints (GUI: OpenGL details) is not the output
            self.client = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        c = self.client
        pybullet.setGravity(0.0, 0.0, -GRAVITY_M_S2, physicsClientId=c)
        pybullet.setPhysicsEngineParameter(
            fixedTimeStep=self.timestep_s,
            numSubSteps=0,
            numSolverIterations=SOLVER_ITERATIONS,
            physicsClientId=c,
        )
        self.hand = pybullet.loadURDF(
            str(URDF_PATH),
            basePosition=(0.0, 0.0, 0.0),
            baseOrientation=(0.0, 0.0, 0.0, 1.0),
            useFixedBase=True,
            # Implicit cylinders: the rollers are exact (a mesh hull would add ~1 mm margin).
            flags=pybullet.URDF_USE_INERTIA_FROM_FILE | pybullet.URDF_USE_IMPLICIT_CYLINDER,
            physicsClientId=c,
        )
        self.joint_index: dict[str, int] = {}
        for j in range(pybullet.getNumJoints(self.hand, physicsClientId=c)):
            name = pybullet.getJointInfo(self.hand, j, physicsClientId=c)[1].decode()
            self.joint_index[name] = j
        missing = set(JOINT_NAMES) - set(self.joint_index)
        if missing:
            raise ValueError(f"URDF {URDF_PATH} lacks joints {sorted(missing)}")
        self._indices = [self.joint_index[n] for n in JOINT_NAMES]
        self.roller_link = {i: self.joint_index[f"roller_{i}"] for i in (1, 2, 3)}
        self.object = self._create_object(obj)
        self._set_contact_dynamics()
        self.fingers_in_grasp: tuple[int, ...] = ()
        self.stand: int | None = None  # the stand an object rests on (place_on_stand)
        self.table: int | None = None  # the table an object rests on (place_on_table)
        # current targets, per joint name
        self._position = {n: 0.0 for n in JOINT_NAMES}
        self._velocity = {n: 0.0 for n in JOINT_NAMES}
        self._effort = {n: self._default_effort(n) for n in JOINT_NAMES}
        # position targets follow the commanded ones at the joints' speed limits
        self.slew = SlewLimiter(n for n in JOINT_NAMES if not limits_of(n).continuous)
        self.grip_effort_max_nm = limits_of("proximal_1").effort  # rollerctl sim lowers it
        self._held = False
        self.command_timeout_s = COMMAND_TIMEOUT_S
        self.last_command_s = -math.inf
        self._apply()

    # ------------------------------------------------------------------ construction
    def _create_object(self, obj: ObjectSpec) -> int:
        c = self.client
        col, vis = OBJECT_BUILDERS[obj.shape](obj, c)
        body = pybullet.createMultiBody(
            baseMass=obj.mass_kg,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=(0.0, 0.0, 0.3),
            physicsClientId=c,
        )
        pybullet.changeDynamics(
            body,
            -1,
            lateralFriction=obj.friction,
            spinningFriction=0.0,
            rollingFriction=0.0,
            restitution=0.0,
            linearDamping=0.0,
            angularDamping=0.0,
            activationState=pybullet.ACTIVATION_STATE_DISABLE_SLEEPING,
            physicsClientId=c,
        )
        return body

    def _set_contact_dynamics(self) -> None:
        c, p = self.client, self.contact
        mu_obj = max(self.obj.friction, 1e-6)
        for link in (-1, *self.roller_link.values()):
            pybullet.changeDynamics(
                self.hand,
                link,
                lateralFriction=p.neoprene_lateral_friction,
                spinningFriction=p.torsional_friction_m / mu_obj,
                rollingFriction=p.rolling_friction_m / mu_obj,
                restitution=0.0,
                contactStiffness=p.stiffness_n_m,
                contactDamping=p.damping_n_s_m,
                physicsClientId=c,
            )

    @staticmethod
    def _default_effort(name: str) -> float:
        if name.startswith("proximal"):
            return DEFAULT_SQUEEZE_EFFORT
        return limits_of(name).effort

    # ------------------------------------------------------------------ placement
    def reset(
        self,
        q_by_name: Mapping[str, float],
        object_position_G: Iterable[float],
        object_orientation_xyzw: Iterable[float] = (0.0, 0.0, 0.0, 1.0),
    ) -> None:
        """Teleport joints and object (zero velocities) and hold the joints there."""
        c = self.client
        for name in JOINT_NAMES:
            q = float(q_by_name.get(name, 0.0))
            pybullet.resetJointState(self.hand, self.joint_index[name], q, 0.0, physicsClientId=c)
            self._position[name] = q
            self._velocity[name] = 0.0
        self.slew.reset(self._position)
        pybullet.resetBasePositionAndOrientation(
            self.object,
            [float(v) for v in object_position_G],
            [float(v) for v in object_orientation_xyzw],
            physicsClientId=c,
        )
        pybullet.resetBaseVelocity(self.object, (0, 0, 0), (0, 0, 0), physicsClientId=c)
        self._held = False
        self._apply()

    def place_on_stand(
        self,
        q_by_name: Mapping[str, float],
        object_position_G: Iterable[float],
        stand_radius_m: float = STAND_RADIUS_M,
    ) -> None:
        """The hand at ``q_by_name`` and the object resting free on a stand at its position.

        :meth:`add_stand` under it; the object is dropped from just above it and settles.
        While the hand holds the object the stand steps back ``STAND_DROP_M`` (an arm lifting
        the hand off it), out of the way of the manipulation; it comes back under the object
        when the hand lets go (:meth:`_stand_step`).
        """
        position = np.array([float(v) for v in object_position_G])
        self.add_stand(position, stand_radius_m)
        self._drop_onto_support(q_by_name, position)

    def _drop_onto_support(self, q_by_name: Mapping[str, float], position_G: np.ndarray) -> None:
        """The hand at ``q_by_name``, the object dropped from just above ``position_G``."""
        self.reset(q_by_name, position_G + np.array([0.0, 0.0, 5e-4]))
        self.fingers_in_grasp = ()
        self.step(max(1, round(SETTLE_S / self.timestep_s)))

    def add_stand(
        self,
        object_position_G: Iterable[float],
        stand_radius_m: float = STAND_RADIUS_M,
        lowered_m: float = 0.0,
    ) -> None:
        """A stand for the object resting at ``object_position_G`` (``lowered_m`` below it).

        Three fixed pins from the palm, ``stand_radius_m`` around the object's axis, whose
        tips touch the object there (a PyBullet body: a released object falls back onto it;
        three tips hold a ball where a flat top would let it roll off).
        """
        position = np.array([float(v) for v in object_position_G])
        half = self.object_half_height_m()
        edge = stand_radius_m - STAND_PIN_RADIUS_M  # the ball rests on the tips' inner edges
        tips = position[2] - math.sqrt(max(half**2 - edge**2, 0.0))
        self.remove_stand()
        angles = [2.0 * math.pi * k / 3.0 for k in range(3)]
        frames = [(stand_radius_m * math.cos(a), stand_radius_m * math.sin(a), 0.0) for a in angles]
        shape = pybullet.createCollisionShapeArray(
            [pybullet.GEOM_CYLINDER] * 3,
            radii=[STAND_PIN_RADIUS_M] * 3,
            lengths=[tips] * 3,
            collisionFramePositions=frames,
            physicsClientId=self.client,
        )
        visual = pybullet.createVisualShapeArray(
            [pybullet.GEOM_CYLINDER] * 3,
            radii=[STAND_PIN_RADIUS_M] * 3,
            lengths=[tips] * 3,
            visualFramePositions=frames,
            rgbaColors=[(0.6, 0.6, 0.6, 1.0)] * 3,
            physicsClientId=self.client,
        )
        self._stand_base = (position[0], position[1], 0.5 * tips)
        self._stand_held_s = 0.0
        self._stand_lowered_m = lowered_m
        self.stand = pybullet.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=shape,
            baseVisualShapeIndex=visual,
            basePosition=(position[0], position[1], 0.5 * tips - lowered_m),
            physicsClientId=self.client,
        )

    def place_on_table(
        self,
        q_by_name: Mapping[str, float],
        object_position_G: Iterable[float],
        half_width_m: float = TABLE_HALF_WIDTH_M,
    ) -> None:
        """The hand at ``q_by_name`` and the object resting free on a table under it.

        The table: a fixed box on the palm whose top is where the object rests at
        ``object_position_G`` (the tabletop base's stand-in for a table under a hand that
        an arm holds above it); ``half_width_m`` around the object's axis. The object is
        dropped from just above it and settles. Nothing moves the table.
        """
        position = np.array([float(v) for v in object_position_G])
        top = position[2] - self.object_half_height_m()
        if top <= 0.0:
            raise ValueError(f"an object at z = {position[2]:.4f} m does not rest above the palm")
        self.remove_stand()
        half = [half_width_m, half_width_m, 0.5 * top]
        c = self.client
        shape = pybullet.createCollisionShape(
            pybullet.GEOM_BOX, halfExtents=half, physicsClientId=c
        )
        visual = pybullet.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=half, rgbaColor=(0.55, 0.4, 0.25, 1.0), physicsClientId=c
        )
        self.table = pybullet.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=shape,
            baseVisualShapeIndex=visual,
            basePosition=(position[0], position[1], 0.5 * top),
            physicsClientId=c,
        )
        self._drop_onto_support(q_by_name, position)

    def remove_stand(self) -> None:
        """No stand (idempotent)."""
        if self.stand is not None:
            pybullet.removeBody(self.stand, physicsClientId=self.client)
            self.stand = None

    def object_half_height_m(self) -> float:
        """Half the object's vertical extent [m] (its radius for a sphere)."""
        lo, hi = pybullet.getAABB(self.object, physicsClientId=self.client)
        return 0.5 * (hi[2] - lo[2])

    def _roller_distance_m(self, finger: int) -> float:
        pts = pybullet.getClosestPoints(
            self.hand,
            self.object,
            distance=0.05,
            linkIndexA=self.roller_link[finger],
            physicsClientId=self.client,
        )
        return min((pt[8] for pt in pts), default=math.inf)

    def close_on_object(
        self,
        q_by_name: Mapping[str, float],
        object_position_G: Iterable[float],
        object_orientation_xyzw: Iterable[float] = (0.0, 0.0, 0.0, 1.0),
        squeeze_rad: float = DEFAULT_SQUEEZE_RAD,
        effort: float = DEFAULT_SQUEEZE_EFFORT,
        settle_s: float = SETTLE_S,
    ) -> tuple[int, ...]:
        """Place the grasp, press the touching fingers into the object and settle.

        The fingers whose roller is within :data:`CONTACT_SEARCH_M` of the object are in
        the grasp; their proximal target moves ``squeeze_rad`` in the direction that closes
        the roller on the object, with ``effort`` as the force limit.

        Returns:
            The fingers in the grasp.
        """
        self.reset(q_by_name, object_position_G, object_orientation_xyzw)
        c = self.client
        fingers = []
        for i in (1, 2, 3):
            d0 = self._roller_distance_m(i)
            if d0 > CONTACT_SEARCH_M:
                continue
            name = f"proximal_{i}"
            q0 = self._position[name]
            # Which way closes the roller on the object? Probe the geometry.
            j = self.joint_index[name]
            pybullet.resetJointState(self.hand, j, q0 + 1e-3, 0.0, physicsClientId=c)
            sign = 1.0 if self._roller_distance_m(i) < d0 else -1.0
            pybullet.resetJointState(self.hand, j, q0, 0.0, physicsClientId=c)
            lim = limits_of(name)
            self._position[name] = _clip(q0 + sign * squeeze_rad, lim.lower_rad, lim.upper_rad)
            self.slew.reset({name: self._position[name]})
            self._effort[name] = _clip(effort, 0.0, lim.effort)
            fingers.append(i)
        self.fingers_in_grasp = tuple(fingers)
        self._apply()
        self.step(max(1, round(settle_s / self.timestep_s)))
        return self.fingers_in_grasp

    # ------------------------------------------------------------------ actuation
    def command(self, targets: JointTargets, now_s: float) -> None:
        """Apply a joint command received at ``now_s`` (any clock, used by the watchdog)."""
        self.set_targets(targets)
        self.last_command_s = float(now_s)

    def enforce_watchdog(self, now_s: float) -> bool:
        """Hold (:meth:`hold`) if the last command is older than the timeout; True if held.

        Before the first command the sim holds its settled grasp (that is not stale).
        """
        if math.isfinite(self.last_command_s) and now_s - self.last_command_s > (
            self.command_timeout_s
        ):
            self.hold()
        return self._held

    def set_targets(self, targets: JointTargets) -> None:
        """Set joint targets (missing names keep theirs); every value is clipped to limits.

        Positions are goals that the applied targets follow at the joint's speed limit
        (:class:`rollerctl.actuation_limits.SlewLimiter`, advanced by :meth:`step`); a
        proximal effort is clipped to ``grip_effort_max_nm`` too.
        """
        goals: dict[str, float] = {}
        for name, value in targets.position_rad.items():
            if name in self._position and math.isfinite(value):
                lim = limits_of(name)
                if not lim.continuous:
                    goals[name] = _clip(value, lim.lower_rad, lim.upper_rad)
        self.slew.command(goals)
        self.slew.advance(self.timestep_s)  # the first step's worth now: a small move is done
        self._position.update(self.slew.target_rad)
        for name, value in targets.velocity_rad_s.items():
            if name in self._velocity and math.isfinite(value):
                vmax = limits_of(name).velocity_rad_s
                self._velocity[name] = _clip(value, -vmax, vmax)
        for name, value in targets.effort.items():
            if name.startswith("proximal") and name in self._effort and math.isfinite(value):
                self._effort[name] = clamp_effort(name, max(0.0, value), self.grip_effort_max_nm)
        self._held = False
        self._apply()

    def hold(self) -> None:
        """Stop the rollers and hold every other joint at its present position.

        The proximal force limits are kept: the grasp keeps squeezing. Idempotent: calling
        it again while held changes nothing (the hold position is the one of the first call).
        """
        if self._held:
            return
        q = self.joint_state().position_rad
        for k, name in enumerate(JOINT_NAMES):
            if not name.startswith("roller"):
                self._position[name] = float(q[k])
            self._velocity[name] = 0.0
        self.slew.reset(self._position)
        self._held = True
        self._apply()

    @property
    def held(self) -> bool:
        """True while the joints hold after :meth:`hold` (until the next targets)."""
        return self._held

    def _apply(self) -> None:
        c = self.client
        for name in JOINT_NAMES:
            j = self.joint_index[name]
            lim = limits_of(name)
            if name.startswith("roller"):
                pybullet.setJointMotorControl2(
                    self.hand,
                    j,
                    pybullet.VELOCITY_CONTROL,
                    targetVelocity=self._velocity[name],
                    force=lim.effort,
                    physicsClientId=c,
                )
            else:
                pybullet.setJointMotorControl2(
                    self.hand,
                    j,
                    pybullet.POSITION_CONTROL,
                    targetPosition=self._position[name],
                    targetVelocity=self._velocity[name],
                    force=self._effort[name],
                    maxVelocity=lim.velocity_rad_s,
                    physicsClientId=c,
                )

    # ------------------------------------------------------------------ stepping, state
    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` timesteps (position targets slewing toward goals)."""
        for _ in range(n):
            if not self.slew.settled:
                self.slew.advance(self.timestep_s)
                self._position.update(self.slew.target_rad)
                self._apply()
            pybullet.stepSimulation(physicsClientId=self.client)
            if self.stand is not None:
                self._stand_step()
        self.time_s += n * self.timestep_s

    def _stand_step(self) -> None:
        """The stand steps back while the hand holds the object, and returns once it lets go.

        Held: at least two rollers press on the object for ``STAND_HELD_S`` (an arm lifting
        the hand off the stand): the stand moves down at ``STAND_SPEED_M_S`` to
        ``STAND_DROP_M`` below, out of the way of the manipulation. Let go (fewer than two
        rollers pressing): it comes back up under the object (the arm setting it down).
        """
        pressing = {f.finger for f in self.contacts() if f.normal_force_n > 0.05}
        held = len(pressing) >= 2
        self._stand_held_s = self._stand_held_s + self.timestep_s if held else 0.0
        if self._stand_held_s >= STAND_HELD_S:
            goal = STAND_DROP_M
        elif not held:
            goal = 0.0
        else:
            return
        step = STAND_SPEED_M_S * self.timestep_s
        lowered = min(max(goal, self._stand_lowered_m - step), self._stand_lowered_m + step)
        if lowered == self._stand_lowered_m:
            return
        self._stand_lowered_m = lowered
        x, y, z = self._stand_base
        pybullet.resetBasePositionAndOrientation(
            self.stand, (x, y, z - lowered), (0, 0, 0, 1), physicsClientId=self.client
        )

    def joint_state(self) -> JointSample:
        """Positions, velocities and applied motor efforts in :data:`JOINT_NAMES` order."""
        states = pybullet.getJointStates(self.hand, self._indices, physicsClientId=self.client)
        return JointSample(
            position_rad=np.array([s[0] for s in states]),
            velocity_rad_s=np.array([s[1] for s in states]),
            effort=np.array([s[3] for s in states]),
        )

    def q_by_name(self) -> dict[str, float]:
        """Present joint positions by name."""
        q = self.joint_state().position_rad
        return {n: float(v) for n, v in zip(JOINT_NAMES, q, strict=True)}

    def object_state(self) -> ObjectSample:
        """Ground-truth pose and twist of the object in G (= PyBullet's world frame)."""
        c = self.client
        pos, quat = pybullet.getBasePositionAndOrientation(self.object, physicsClientId=c)
        lin, ang = pybullet.getBaseVelocity(self.object, physicsClientId=c)
        return ObjectSample(np.array(pos), np.array(quat), np.array(lin), np.array(ang))

    def contacts(self) -> list[ContactSample]:
        """Active roller-object contacts."""
        out = []
        link_finger = {link: i for i, link in self.roller_link.items()}
        for pt in pybullet.getContactPoints(self.hand, self.object, physicsClientId=self.client):
            finger = link_finger.get(pt[3])
            if finger is None:
                continue
            out.append(
                ContactSample(
                    finger=finger,
                    position_on_roller_m=np.array(pt[5]),
                    normal_G=np.array(pt[7]),
                    normal_force_n=float(pt[9]),
                    distance_m=float(pt[8]),
                )
            )
        return out

    def link_frame(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World (G) position and 3x3 rotation of the child link of joint ``name``."""
        ls = pybullet.getLinkState(
            self.hand,
            self.joint_index[name],
            computeForwardKinematics=True,
            physicsClientId=self.client,
        )
        rot = np.array(pybullet.getMatrixFromQuaternion(ls[5])).reshape(3, 3)
        return np.array(ls[4]), rot

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if self.client >= 0:
            try:
                pybullet.disconnect(physicsClientId=self.client)
            except pybullet.error:
                pass
            self.client = -1

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
