"""PNG pictures of the hand with PyBullet's TinyRenderer (CPU, headless, no GL needed).

- :func:`render_scene_png` renders a running :class:`rollerctl.sim.scene.Scene` as it is (the sim's
  ``--snapshot DIR`` frames).
- :func:`render_png` renders the hand in a given joint configuration with the object at a
  given pose, for documentation and the demo's contact sheet; it keeps one private DIRECT
  client per object shape, so repeated calls are cheap (~10 ms at 320x240).

PNG files are written by :func:`write_png` (zlib + the PNG chunk format; no imaging library).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rollerctl.sim.scene import ObjectSpec, Scene, pybullet  # imported there, without its banner

__all__ = [
    "DEFAULT_CAMERA",
    "Camera",
    "render_png",
    "render_scene",
    "render_scene_png",
    "write_png",
]


@dataclass(frozen=True)
class Camera:
    """A look-at camera orbiting a target point in G."""

    target_G: tuple[float, float, float] = (0.0, 0.02, 0.07)  # [m]
    distance_m: float = 0.27
    yaw_deg: float = 35.0  # about Z_G
    pitch_deg: float = -25.0
    fov_deg: float = 40.0

    def view_matrix(self) -> list[float]:
        """PyBullet view matrix (Z_G up)."""
        return list(
            pybullet.computeViewMatrixFromYawPitchRoll(
                self.target_G, self.distance_m, self.yaw_deg, self.pitch_deg, 0.0, 2
            )
        )

    def projection_matrix(self, width: int, height: int) -> list[float]:
        """PyBullet projection matrix for an image of ``width`` x ``height`` pixels."""
        return list(pybullet.computeProjectionMatrixFOV(self.fov_deg, width / height, 0.01, 3.0))


DEFAULT_CAMERA = Camera()


def write_png(path: str | Path, rgb: np.ndarray) -> Path:
    """Write an ``(H, W, 3)`` uint8 image as an 8-bit RGB PNG."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    height, width, _ = rgb.shape
    rows = np.concatenate([np.zeros((height, 1), np.uint8), rgb.reshape(height, -1)], axis=1)

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    png = (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(rows.tobytes(), 6))
        + chunk(b"IEND", b"")
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(png)
    return path


def _image(client: int, width: int, height: int, camera: Camera) -> np.ndarray:
    _, _, rgba, _, _ = pybullet.getCameraImage(
        width,
        height,
        camera.view_matrix(),
        camera.projection_matrix(width, height),
        lightDirection=(0.4, -0.6, 1.0),
        shadow=0,
        renderer=pybullet.ER_TINY_RENDERER,
        physicsClientId=client,
    )
    return np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[:, :, :3]


def render_scene(
    scene: Scene, width: int = 320, height: int = 240, camera: Camera = DEFAULT_CAMERA
) -> np.ndarray:
    """RGB image ``(H, W, 3)`` of a scene as it is now."""
    return _image(scene.client, width, height, camera)


def render_scene_png(
    scene: Scene,
    path: str | Path,
    width: int = 320,
    height: int = 240,
    camera: Camera = DEFAULT_CAMERA,
) -> Path:
    """Render a scene as it is now to a PNG file."""
    return write_png(path, render_scene(scene, width, height, camera))


_RENDER_SCENES: dict[ObjectSpec, Scene] = {}


def render_png(
    q_by_name: Mapping[str, float],
    object_pose: tuple[Iterable[float], Iterable[float]] | None,
    path: str | Path,
    width: int = 640,
    height: int = 480,
    camera: Camera = DEFAULT_CAMERA,
    obj: ObjectSpec | None = None,
    stand: tuple[Iterable[float], float] | None = None,
) -> Path:
    """Render the hand at joint angles ``q_by_name`` [rad] to a PNG file.

    Args:
        q_by_name: Joint angles by wire name (missing joints at 0).
        object_pose: ``(position_G [m], orientation_xyzw)`` of the object, or None to
            leave it out of the picture.
        path: Output file.
        width: Image width [px].
        height: Image height [px].
        camera: The camera.
        obj: The object (default: the nominal sphere).
        stand: ``(where the object rested on it [m], how far it stepped back [m])`` of the
            stand (:meth:`Scene.add_stand`), or None for none.

    Returns:
        The written path.
    """
    spec = obj if obj is not None else ObjectSpec.sphere()
    scene = _RENDER_SCENES.get(spec)
    if scene is None:
        scene = _RENDER_SCENES[spec] = Scene(spec)
    if object_pose is None:
        position, orientation = (0.0, 0.0, -10.0), (0.0, 0.0, 0.0, 1.0)
    else:
        position, orientation = object_pose
    if stand is None:
        scene.remove_stand()
    else:
        scene.add_stand(stand[0], lowered_m=stand[1])
    scene.reset(q_by_name, position, orientation)
    return write_png(path, _image(scene.client, width, height, camera))
