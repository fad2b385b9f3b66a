"""Transform stage: world -> camera -> clip -> raster, as in CONVENTIONS.md.

Camera space is right-handed: x right, y up, the camera looking down -z. ``depth_camera`` is
the distance along the view axis, ``-z_camera``. Clip space is homogeneous,
``(x_clip, y_clip, w)`` with ``w = depth_camera`` (perspective) or ``w = 1`` (parallel);
the view volume is ``-w <= x_clip, y_clip <= w`` and ``depth_camera >= near``. Raster space has
its origin at the top-left corner, x right, y down; pixel ``(i, j)`` has its centre at
``(i + 0.5, j + 0.5)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .scene.model import Camera

# The view as the kernels read it (View.as_array): one float64 row, offsets named once here.
V_WORLD_FROM_CAMERA = 0  # world_from_camera[:3, :], row-major, 12 numbers
V_PERSPECTIVE = 12  # 1.0 perspective, 0.0 parallel
V_X_SCALE, V_Y_SCALE = 13, 14
V_WIDTH, V_HEIGHT, V_NEAR = 15, 16, 17
V_EYE = 18  # eye_world, 3 numbers
V_FORWARD = 21  # forward_world, 3 numbers
V_INV_X_SCALE, V_INV_Y_SCALE = 24, 25
V_CAMERA_FROM_WORLD = 26  # the rotation camera_from_world[:3, :3], row-major, 9 numbers
VIEW_COLUMNS = 35


@dataclass(frozen=True)
class View:
    """Everything the pipeline needs to know about the camera, as numbers.

    Attributes
    ----------
    camera_from_world, world_from_camera : (4, 4) float64
    perspective : bool
    x_scale, y_scale : float
        ``x_clip = x_scale * x_camera`` and ``y_clip = y_scale * y_camera``. Perspective:
        ``1 / (tan(fov/2) * aspect)`` and ``1 / tan(fov/2)``; parallel: ``2 / view_width`` and
        ``2 / view_height``.
    width_px, height_px : int
    near : float
        Near plane distance along the view axis, world units.
    eye_world, forward_world : (3,) float64
    """

    camera_from_world: np.ndarray
    world_from_camera: np.ndarray
    perspective: bool
    x_scale: float
    y_scale: float
    width_px: int
    height_px: int
    near: float
    eye_world: np.ndarray
    forward_world: np.ndarray

    def as_array(self) -> np.ndarray:
        """The view packed for the kernels: (VIEW_COLUMNS,) float64 at the ``V_*`` offsets."""
        packed = np.concatenate(
            [
                self.world_from_camera[:3, :].ravel(),
                [float(self.perspective), self.x_scale, self.y_scale],
                [self.width_px, self.height_px, self.near],
                self.eye_world,
                self.forward_world,
                [1.0 / self.x_scale, 1.0 / self.y_scale],
                self.camera_from_world[:3, :3].ravel(),
            ]
        ).astype(np.float64)
        assert packed.shape == (VIEW_COLUMNS,)
        return packed


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """``camera_from_world`` for a camera at ``eye`` looking at ``target``."""
    forward = target - eye
    forward = forward / np.linalg.norm(forward)
    right = _cross(forward, up)
    right = right / np.linalg.norm(right)
    true_up = _cross(right, forward)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = right, true_up, -forward
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def make_view(camera: Camera, *, width_px: int | None = None, height_px: int | None = None) -> View:
    """Build the :class:`View` of a camera, optionally at another resolution."""
    width = int(width_px or camera.width_px)
    height = int(height_px or camera.height_px)
    aspect = width / height
    camera_from_world = look_at(camera.eye, camera.look_at, camera.up)
    if camera.projection == "perspective":
        t = math.tan(math.radians(camera.fov_deg) / 2.0)
        x_scale, y_scale = 1.0 / (t * aspect), 1.0 / t
    else:
        x_scale, y_scale = 2.0 / (camera.view_height * aspect), 2.0 / camera.view_height
    forward = camera.look_at - camera.eye
    return View(
        camera_from_world=camera_from_world,
        world_from_camera=np.linalg.inv(camera_from_world),
        perspective=camera.projection == "perspective",
        x_scale=x_scale,
        y_scale=y_scale,
        width_px=width,
        height_px=height,
        near=camera.near,
        eye_world=camera.eye.astype(np.float64),
        forward_world=forward / np.linalg.norm(forward),
    )


def raster_from_camera(view: View, p_camera: np.ndarray) -> np.ndarray:
    """Project camera-space points (..., 3) to raster ``(x, y, depth_camera)`` (..., 3).

    A reference implementation (the kernels inline the same arithmetic).
    """
    depth = -p_camera[..., 2]
    w = depth if view.perspective else np.ones_like(depth)
    x_ndc = view.x_scale * p_camera[..., 0] / w
    y_ndc = view.y_scale * p_camera[..., 1] / w
    return np.stack([(x_ndc + 1.0) * 0.5 * view.width_px, (1.0 - y_ndc) * 0.5 * view.height_px, depth], axis=-1)
