"""The hand drawn in a viser scene: links, object, contacts and twists, all in the palm frame G.

:class:`HandScene` owns every scene node that ``rollerctl view`` draws on a
``viser.ViserServer`` (created by the caller, who chooses host and port). Each ``show_*``
method takes wire messages (:mod:`rollerctl.messages`) or nothing (hide):

- the hand: the URDF's visual geometry through Pinocchio's ``ViserVisualizer``, posed at the
  measured joint angles (``state/joints``);
- the object: the controller's estimate (``state/object``) as a solid sphere with its body
  axes, the sim's ground truth (``sim/object``) as a green wireframe sphere;
- the contacts of the rollers with the estimated object (:func:`rollerctl.contact.contacts`
  on the model at the measured angles): points and normals (roller into object), for each
  finger whose roller is within :data:`CONTACT_GAP_M` of the surface;
- the commanded (``cmd/twist``, thick) and estimated (``state/object``, thin, 4 mm above)
  twists as arrows from the object's centre, scaled by :data:`ARROW_M_PER_M_S` and
  :data:`ARROW_M_PER_RAD_S`.

The object is a sphere of the radius given (the wire carries no shape; ``--radius`` is the
same flag as the controller's and the sim's).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import viser
from pinocchio.visualize import ViserVisualizer

from rollerctl.contact import Contact, Sphere, contacts, pose_from_position
from rollerctl.exceptions import ContactError
from rollerctl.messages import JointState, ObjectState, Twist
from rollerctl.model import N_JOINTS, HandModel
from rollerctl.params import JOINT_NAMES

__all__ = [
    "ARROW_M_PER_M_S",
    "ARROW_M_PER_RAD_S",
    "CAMERA_LOOK_AT_G",
    "CAMERA_POSITION_G",
    "COMMANDED_ANGULAR_RGB",
    "COMMANDED_LINEAR_RGB",
    "CONTACT_GAP_M",
    "CONTACT_RGB",
    "ESTIMATED_ANGULAR_RGB",
    "ESTIMATED_LINEAR_RGB",
    "ESTIMATE_ARROW_OFFSET_M",
    "ESTIMATE_OPACITY",
    "ESTIMATE_RGB",
    "MIN_ARROW_M",
    "NORMAL_LENGTH_M",
    "TRUTH_RGB",
    "Drawn",
    "HandScene",
]

CONTACT_GAP_M = 0.002  # [m] a roller this close to the estimated surface is drawn in contact
NORMAL_LENGTH_M = 0.02  # [m] drawn length of a contact normal
ARROW_M_PER_M_S = 5.0  # [m per m/s] drawn length of a linear velocity (10 mm/s -> 50 mm)
ARROW_M_PER_RAD_S = 0.1  # [m per rad/s] drawn length of an angular velocity (0.5 -> 50 mm)
ESTIMATE_ARROW_OFFSET_M = (0.0, 0.0, 0.004)  # [m] estimated arrows sit beside the commanded
MIN_ARROW_M = 5e-4  # [m] shorter arrows are hidden (a zero twist draws nothing)

# Colours, RGB 0-255 (the legend of README's `rollerctl view` section).
ESTIMATE_RGB = (214, 40, 160)  # magenta: the controller's estimate, solid
ESTIMATE_OPACITY = 0.75
TRUTH_RGB = (30, 190, 70)  # green: the sim's ground truth, wireframe
CONTACT_RGB = (230, 30, 30)  # red: contact points and normals
COMMANDED_LINEAR_RGB = (20, 90, 255)  # blue
COMMANDED_ANGULAR_RGB = (0, 190, 230)  # cyan
ESTIMATED_LINEAR_RGB = (255, 140, 0)  # orange
ESTIMATED_ANGULAR_RGB = (240, 210, 0)  # yellow

# A view that frames the hand and the nominal grasp (Z_G up).
CAMERA_POSITION_G = (0.13, -0.16, 0.15)  # [m]
CAMERA_LOOK_AT_G = (0.015, 0.02, 0.07)  # [m]


@dataclass(frozen=True)
class Drawn:
    """What the scene shows now (for the status panel and tests).

    Attributes:
        theta_rad: joint angles the hand is drawn at, JOINT_NAMES order.
        estimate_G: drawn position of the estimated object [m], or None (hidden).
        truth_G: drawn position of the ground truth [m], or None (hidden).
        contacts: the contacts drawn, by finger.
    """

    theta_rad: np.ndarray
    estimate_G: np.ndarray | None
    truth_G: np.ndarray | None
    contacts: dict[int, Contact]


def _wxyz(quat_xyzw: list[float]) -> np.ndarray:
    x, y, z, w = quat_xyzw
    return np.array([w, x, y, z])


def _arrow(start: np.ndarray, vector: np.ndarray) -> np.ndarray:
    return np.stack([start, start + vector])[None, :, :]


class HandScene:
    """Every node ``rollerctl view`` draws, on a server the caller created."""

    def __init__(
        self,
        server: viser.ViserServer,
        model: HandModel,
        object_radius_m: float,
    ) -> None:
        self.server = server
        self.model = model
        self.shape = Sphere(object_radius_m)
        self.theta_rad = np.zeros(N_JOINTS)
        self._estimate: ObjectState | None = None
        scene = server.scene
        scene.set_up_direction("+z")
        server.initial_camera.position = CAMERA_POSITION_G
        server.initial_camera.look_at = CAMERA_LOOK_AT_G
        scene.add_grid("/grid", width=0.3, height=0.3, cell_size=0.01, position=(0, 0.02, -0.0301))
        urdf = str(model.urdf_path)
        self._hand = ViserVisualizer(
            model.model,
            pin.buildGeomFromUrdf(model.model, urdf, pin.GeometryType.COLLISION),  # hidden
            pin.buildGeomFromUrdf(model.model, urdf, pin.GeometryType.VISUAL),
        )
        # Our server. Left to itself, initViewer opens one on viser's defaults, every
        # interface and port 8080: viser 1.x swallows the `server_port` it passes.
        self._hand.initViewer(viewer=server)
        self._hand.loadViewerModel(rootNodeName="/hand")
        r = object_radius_m
        self._estimate_frame = scene.add_frame(
            "/object/estimate", axes_length=1.35 * r, axes_radius=0.0012, visible=False
        )
        scene.add_icosphere(  # see-through: the contacts and normals inside stay visible
            "/object/estimate/sphere", radius=r, color=ESTIMATE_RGB, opacity=ESTIMATE_OPACITY
        )
        self._truth = scene.add_icosphere(
            "/object/truth",
            radius=1.01 * r,
            color=TRUTH_RGB,
            wireframe=True,
            subdivisions=2,
            visible=False,
        )
        arrow = {"shaft_radius": 0.0008, "head_radius": 0.002, "head_length": 0.004}
        thick = {"shaft_radius": 0.0013, "head_radius": 0.0032, "head_length": 0.006}
        zero = np.zeros((1, 2, 3))
        self._normals = scene.add_arrows(
            "/contacts/normals", zero, CONTACT_RGB, visible=False, **arrow
        )
        self._points = scene.add_point_cloud(
            "/contacts/points",
            np.zeros((1, 3)),
            CONTACT_RGB,
            point_size=0.005,
            point_shape="circle",
            visible=False,
        )
        self._arrows = {
            name: scene.add_arrows(f"/twist/{name}", zero, rgb, visible=False, **size)
            for name, rgb, size in (
                ("commanded_linear", COMMANDED_LINEAR_RGB, thick),
                ("commanded_angular", COMMANDED_ANGULAR_RGB, thick),
                ("estimated_linear", ESTIMATED_LINEAR_RGB, arrow),
                ("estimated_angular", ESTIMATED_ANGULAR_RGB, arrow),
            )
        }
        self.drawn = Drawn(self.theta_rad.copy(), None, None, {})
        self.show_hand(None)

    @staticmethod
    def legend() -> str:
        """What each colour means (markdown)."""
        return (
            "magenta, see-through: estimate (`state/object`) · green wireframe: sim ground "
            "truth (`sim/object`) · red: contacts and normals (roller into object) · thick "
            "blue/cyan: commanded v/ω · thin orange/yellow: estimated v/ω "
            f"(50 mm = {0.05 / ARROW_M_PER_M_S * 1e3:g} mm/s or {0.05 / ARROW_M_PER_RAD_S:g} rad/s)"
        )

    def show_hand(self, joints: JointState | None) -> None:
        """Pose the links at the measured joint angles (joints absent keep their last angle)."""
        if joints is not None:
            for name, q in zip(joints.name, joints.position, strict=True):
                self.theta_rad[JOINT_NAMES.index(name)] = q
        self._hand.display(self.model.to_pinocchio(self.theta_rad))

    def show_objects(self, estimate: ObjectState | None, truth: ObjectState | None) -> None:
        """Draw the estimated and the true object (None hides it)."""
        self._estimate = estimate
        self._estimate_frame.visible = estimate is not None
        if estimate is not None:
            self._estimate_frame.position = np.array(estimate.position)
            self._estimate_frame.wxyz = _wxyz(estimate.orientation)
        self._truth.visible = truth is not None
        if truth is not None:
            self._truth.position = np.array(truth.position)
            self._truth.wxyz = _wxyz(truth.orientation)

    def show_contacts(self) -> dict[int, Contact]:
        """Draw the rollers' contacts with the estimated object at the drawn joint angles."""
        found: dict[int, Contact] = {}
        if self._estimate is not None:
            pose = pose_from_position(
                np.array(self._estimate.position), np.array(self._estimate.orientation)
            )
            try:
                every = contacts(self.model, self.theta_rad, self.shape, pose)
            except ContactError:
                every = {}
            found = {i: c for i, c in every.items() if c.gap_m < CONTACT_GAP_M}
        visible = bool(found)
        self._points.visible = self._normals.visible = visible
        if visible:
            ordered = [found[i] for i in sorted(found)]
            self._points.points = np.array([c.point_G for c in ordered], dtype=np.float32)
            self._normals.points = np.concatenate(
                [_arrow(c.point_G, NORMAL_LENGTH_M * c.normal_G) for c in ordered]
            ).astype(np.float32)
        return found

    def show_twists(self, commanded: Twist | None, estimate: ObjectState | None) -> None:
        """Arrows from the estimated object's centre: commanded and estimated v and ω."""
        vectors: dict[str, np.ndarray | None] = {
            "commanded_linear": None,
            "commanded_angular": None,
            "estimated_linear": None,
            "estimated_angular": None,
        }
        if estimate is not None:
            vectors["estimated_linear"] = ARROW_M_PER_M_S * np.array(estimate.linear)
            vectors["estimated_angular"] = ARROW_M_PER_RAD_S * np.array(estimate.angular)
            if commanded is not None:
                vectors["commanded_linear"] = ARROW_M_PER_M_S * np.array(commanded.linear)
                vectors["commanded_angular"] = ARROW_M_PER_RAD_S * np.array(commanded.angular)
        centre = np.zeros(3) if estimate is None else np.array(estimate.position)
        for name, vector in vectors.items():
            handle = self._arrows[name]
            if vector is None or float(np.linalg.norm(vector)) < MIN_ARROW_M:
                handle.visible = False
                continue
            start = centre + (ESTIMATE_ARROW_OFFSET_M if name.startswith("estimated") else 0)
            handle.points = _arrow(start, vector).astype(np.float32)
            handle.visible = True

    def update(
        self,
        joints: JointState | None,
        estimate: ObjectState | None,
        truth: ObjectState | None,
        commanded: Twist | None,
    ) -> Drawn:
        """Redraw everything in one batch; returns what is drawn."""
        with self.server.atomic():
            self.show_hand(joints)
            self.show_objects(estimate, truth)
            found = self.show_contacts()
            self.show_twists(commanded, estimate)
        self.drawn = Drawn(
            self.theta_rad.copy(),
            None if estimate is None else np.array(estimate.position),
            None if truth is None else np.array(truth.position),
            found,
        )
        return self.drawn
