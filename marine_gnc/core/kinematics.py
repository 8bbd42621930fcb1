"""Kinematics in Fossen's notation: NED/FRD, zyx Euler angles, flat-earth geodesy.

Pure numpy, no ROS. Angles in radians, positions in metres.

Public functions
----------------
ssa, Rz, R2, Rzyx, J_Theta (Tzyx), Smtrx, euler_to_quat, quat_floats, quat_to_euler,
quat_to_rotation, rotation_rows,
llh_to_ned, ned_to_llh.
"""

from __future__ import annotations

import math

import numpy as np

from marine_gnc.core.validation import finite_array, finite_scalar

#: WGS-84 semi-major axis (m) and flattening.
WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
#: the dtype of the arrays of the quick paths here
_F64 = np.dtype(np.float64)


def ssa(angle):
    """Smallest signed angle: map an angle (or array) to [-pi, pi).

    Parameters
    ----------
    angle : float or array_like
        Angle(s) in radians.

    Returns
    -------
    float or numpy.ndarray
        The same angle(s) wrapped to [-pi, pi).
    """
    if isinstance(angle, float):
        # Python's float % is numpy's mod (fmod, then the sign fix): the same bits, 10x faster.
        return float((angle + math.pi) % (2.0 * math.pi) - math.pi)
    wrapped = np.mod(np.asarray(angle, dtype=float) + math.pi, 2.0 * math.pi) - math.pi
    if np.ndim(wrapped) == 0:
        return float(wrapped)
    return wrapped


def Rz(psi: float) -> np.ndarray:
    """Rotation about z (yaw), R(psi) of the 3-DOF model (Fossen (2.66) in 3 DOF).

    Maps body-fixed (u, v, r) to NED (N_dot, E_dot, psi_dot) when used as the
    3x3 matrix [[c, -s, 0], [s, c, 0], [0, 0, 1]].
    """
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def R2(psi: float) -> np.ndarray:
    """2x2 R(psi) (Fossen (2.66) in the horizontal plane): body (x, y) to NED (N, E), the
    upper-left block of :func:`Rz` (a C-contiguous copy)."""
    return Rz(psi)[:2, :2].copy()


def Rzyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """Rotation matrix from BODY (FRD) to NED for zyx Euler angles (Fossen (2.18))."""
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    return np.array([
        [cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth],
        [spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi],
        [-sth, cth * sphi, cth * cphi],
    ])


def J_Theta(phi: float, theta: float) -> np.ndarray:
    """Euler-angle rate transform T(Theta): Theta_dot = T(Theta) omega (Fossen (2.41)).

    Raises
    ------
    ValueError
        At the singularity theta = +-90 deg.
    """
    cth = math.cos(theta)
    if abs(cth) < 1e-9:
        raise ValueError('J_Theta is singular for theta = +-90 deg')
    cphi, sphi = math.cos(phi), math.sin(phi)
    tth = math.tan(theta)
    return np.array([
        [1.0, sphi * tth, cphi * tth],
        [0.0, cphi, -sphi],
        [0.0, sphi / cth, cphi / cth],
    ])


#: Fossen's MSS name for the same transform.
Tzyx = J_Theta


def Smtrx(a: np.ndarray) -> np.ndarray:
    """Skew-symmetric cross-product matrix: Smtrx(a) @ b == cross(a, b)."""
    a = np.asarray(a, dtype=float)
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def quat_floats(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of zyx Euler angles as Python floats (the ROS field order).

    In floats: a message holds floats, and four numpy scalars cost more than the arithmetic.
    """
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    return x, y, z, w


def euler_to_quat(phi: float, theta: float, psi: float) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of zyx Euler angles (the ROS field order)."""
    return np.array(quat_floats(phi, theta, psi))


def quat_to_euler(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """Zyx Euler angles (phi, theta, psi) of a quaternion given as (x, y, z, w).

    The quaternion is normalized first; a zero quaternion raises ``ValueError``.
    """
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 1e-12 or not math.isfinite(n):
        raise ValueError('quaternion has zero or non-finite norm')
    x, y, z, w = x / n, y / n, z / n, w / n
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    theta = math.asin(s)
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return phi, theta, psi


def _radii(lat0: float) -> tuple[float, float]:
    """Meridian (R_N) and prime-vertical (R_E) radii of curvature at latitude lat0 (rad)."""
    s2 = math.sin(lat0) ** 2
    r_e = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s2)
    r_n = r_e * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2)
    return r_n, r_e


def llh_to_ned(lat: float, lon: float, h: float,
               lat0: float, lon0: float, h0: float = 0.0) -> np.ndarray:
    """Flat-earth (local tangent plane) NED position of (lat, lon, h) about a datum.

    Latitudes and longitudes in radians, heights in metres (Fossen (2.98)-(2.99)
    linearized about the datum). Accurate to centimetres within a few km.
    """
    r_n, r_e = _radii(lat0)
    dlon = ssa(lon - lon0)
    north = (lat - lat0) * (r_n + h0)
    east = dlon * (r_e + h0) * math.cos(lat0)
    down = h0 - h
    return np.array([north, east, down])


def ned_to_llh(north: float, east: float, down: float,
               lat0: float, lon0: float, h0: float = 0.0) -> tuple[float, float, float]:
    """Inverse of :func:`llh_to_ned`: (lat, lon, h) in radians and metres."""
    r_n, r_e = _radii(lat0)
    lat = lat0 + north / (r_n + h0)
    lon = ssa(lon0 + east / ((r_e + h0) * math.cos(lat0)))
    h = h0 - down
    return lat, lon, h


def rotation_rows(x: float, y: float, z: float, w: float) -> tuple[tuple[float, ...], ...]:
    """The rows of :func:`quat_to_rotation` as tuples of floats (normalized first; a zero
    or non-finite norm raises ValueError): for the callers that read a few entries."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError('quaternion has zero or non-finite norm')
    x, y, z, w = x / n, y / n, z / n, w / n
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    )


def quat_to_rotation(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w), normalized first; a zero or non-finite
    norm raises ValueError."""
    return np.array(rotation_rows(x, y, z, w))


def remove_lever_arm(p_ant_ned, psi: float, antenna) -> np.ndarray:
    """Vessel reference point [N, E] from a GNSS antenna position (the inverse of
    :meth:`marine_gnc.sim.sensors.Gnss.measure`'s lever arm at heading psi).

    ``p_ant_ned`` is 2 or 3 numbers (a down component is ignored); ValueError with the
    reason on anything else or on non-finite values.
    """
    z = _lever_arm_quick(p_ant_ned, psi, antenna)
    return _remove_lever_arm_checked(p_ant_ned, psi, antenna) if z is None else z


def _lever_arm_quick(p, psi, antenna) -> np.ndarray | None:
    """:func:`remove_lever_arm` for what the observers pass every fix, a float64 2-vector
    with a finite sum and a finite float heading, on Python floats (the operations of
    :func:`_remove_lever_arm_checked`, so the same bits: 1.4 us against 3.5 us, timeit);
    None for anything else, which takes the full checks and their refusals."""
    if type(p) is not np.ndarray or p.dtype is not _F64 or p.shape != (2,) \
            or type(psi) is not float or not math.isfinite(psi):
        return None
    n, e = p.tolist()
    if not math.isfinite(n + e):
        return None
    c, s = math.cos(psi), math.sin(psi)
    a0, a1 = float(antenna[0]), float(antenna[1])
    return np.array((n - (c * a0 - s * a1), e - (s * a0 + c * a1)))


def _remove_lever_arm_checked(p_ant_ned, psi: float, antenna) -> np.ndarray:
    """:func:`remove_lever_arm` with every input checked (ValueError with the reason)."""
    try:
        p = None if isinstance(p_ant_ned, str) else np.asarray(p_ant_ned, dtype=float)
    except (TypeError, ValueError):
        p = None
    if p is None or p.shape not in ((2,), (3,)):
        raise ValueError(f'p_ant_ned: expected 2 or 3 numbers, got {p_ant_ned!r}')
    p = finite_array('p_ant_ned', p, p.shape)[:2]
    psi = finite_scalar('psi_meas', psi)
    c, s = math.cos(psi), math.sin(psi)
    return p - np.array([c * antenna[0] - s * antenna[1], s * antenna[0] + c * antenna[1]])
