"""
Controlled angles of the postural controllers (Östh 2014, Eq. A7-A8).

All functions are numba kernels that accept scalars or arrays alike. Angles are
in rad, in the sagittal plane of the vehicle frame (x forward, z up).
"""
import numpy as np

from ahbm_ros.model._jit import njit


@njit(error_model='numpy')
def segment_angle_rad(ux, uz):
    """
    Return the sagittal angle of vector (ux, uz) from the vertical, atan(ux/uz).

    Östh 2014, Eq. A7 (head, cervical, lumbar, humerus). uz = 0 gives +-pi/2.
    """
    return np.arctan(ux / uz)


@njit(error_model='numpy')
def included_angle_rad(ax, az, bx, bz):
    """
    Return the angle between vectors a and b, acos(a.b / (|a| |b|)).

    Östh 2014, Eq. A8 (elbow: humerus and ulna vectors). The cosine is clipped
    to [-1, 1] so rounding never yields nan for (anti)parallel vectors.
    """
    c = (ax * bx + az * bz) / (np.sqrt(ax * ax + az * az) * np.sqrt(bx * bx + bz * bz))
    return np.arccos(np.minimum(np.maximum(c, -1.0), 1.0))


@njit
def relative_angle_rad(y, y0):
    """
    Return y - y0 wrapped into (-pi/2, pi/2].

    Angles are taken relative to the initial posture (Östh 2014, Eq. A7-A8,
    MODEL.md 2); atan is pi-periodic, so the difference is wrapped by pi.
    """
    d = y - y0
    return d - np.pi * np.ceil(d / np.pi - 0.5)
