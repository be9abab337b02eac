"""TinyRender's pinhole camera as the four vectors both the ray-traced kernels
(cl_kernels/camera.cl) and the raster pass use.

The device works in camera-relative coordinates (see
runtime/device_scene.py, camera_relative): every position it sees is the
world position minus `origin`, the scene camera's eye, subtracted in
float64.  A camera that moves (the real-time viewer) keeps the scene's
origin; its eye is then near, not at, the origin.
"""

import math

import numpy as np


def camera_vectors(camera, width, height, origin):
    """(eye - origin, forward, right * tan(fov/2) * aspect, up * tan(fov/2)) as float64 (3,) each."""
    eye = np.asarray(camera["eye"], dtype=np.float64)
    at = np.asarray(camera["at"], dtype=np.float64)
    up = np.asarray(camera["up"], dtype=np.float64)
    forward = at - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    half = math.tan(math.radians(camera["fov"]) / 2.0)
    return eye - np.asarray(origin, dtype=np.float64), forward, right * half * (width / height), true_up * half


def camera_args(camera, width, height, origin):
    """The kernels' camera arguments (runtime/kernel_args.py, CAMERA)."""
    from .runtime.kernel_args import CAMERA
    eye, forward, right, up = camera_vectors(camera, width, height, origin)
    return CAMERA.values(cam_origin=eye, cam_forward=forward, cam_right=right, cam_up=up,
                         width=width, height=height)
