"""Frames and message conversion without ROS: the one adapter between messages and vectors.

Pure Python/numpy (no rclpy, no message imports). The decoders take any object with the
fields of the ROS message (an rclpy message, a rosbags message from a bag), so the nodes
(:mod:`marine_gnc.nodes.common` re-exports them), :mod:`marine_gnc.runs.analysis` and the
in-process runner share one implementation of the frame rules. The ``*_wire`` functions give
the value a number has after crossing the ROS interface (encoded by the sender, decoded by the
receiver), so a loop run in one process sees bit for bit what the nodes see.

Inside the stack everything is Fossen's NED/FRD (``map_ned``, ``base_link_frd``); at the
driver boundary a frame id that does not end in ``_ned`` / ``_frd`` is REP-103 ENU/FLU:
p_enu = (y, x, -z)_ned, v_flu = (u, -v, -w), w_flu = (p, -q, -r), yaw_enu = pi/2 - psi.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from marine_gnc.core.kinematics import llh_to_ned, ned_to_llh, quat_floats, rotation_rows
from marine_gnc.core.names import (  # noqa: F401 - frames.MAP_NED, ... for its users
    BASE_FRD, GNSS_LINK, IMU_FRD, MAP_NED)

#: index of surge, sway, yaw in a 6-DOF vector / a 6x6 ROS covariance (x, y, z, roll, pitch, yaw)
DOF3 = (0, 1, 5)


# --------------------------------------------------------------------------- time
def stamp_to_sec(stamp: Any) -> float:
    """A ROS stamp (``sec``, ``nanosec``) in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def sec_to_ns(t: float) -> int:
    """Seconds to integer nanoseconds as a stamp holds them (non-negative)."""
    return int(round(max(t, 0.0) * 1e9))


def stamp_wire(t: float) -> float:
    """The stamp seconds a receiver reads for a message stamped at ``t`` (ns rounding)."""
    ns = sec_to_ns(t)
    return ns // 1_000_000_000 + (ns % 1_000_000_000) * 1e-9


# --------------------------------------------------------------------------- frames
#: The world frames a position input (setpoint, route, state, bias) may be given in, and
#: whether each is NED (True) or REP-103 ENU (False). An empty frame id is the stack's own
#: ``map_ned``. Nothing else is guessed: without tf2 the frame id is the contract, and a
#: typo (``map_NED``, ``mapned``), a body frame (``base_link``, ``base_link_frd``), an
#: ``odom`` frame (no transform to ``map_ned`` here) or a geodetic one (``wgs84``) is refused
#: with the frame named. Add a frame here on purpose (and to doc/api.md).
WORLD_FRAMES: dict[str, bool] = {'map_ned': True, '': True, 'map': False}
#: The body frames a body input (tau, the odometry's child frame, a body velocity setpoint)
#: may be given in: FRD (True) or REP-103 FLU (False); empty: ``base_link_frd``.
BODY_FRAMES: dict[str, bool] = {'base_link_frd': True, '': True, 'base_link': False}


def _frame(table: dict[str, bool], kind: str, frame_id: str, what: str, empty: str) -> bool:
    flag = table.get(frame_id)
    if flag is None:
        raise ValueError(f'unknown {kind} frame "{frame_id[:64]}" for {what} (accepted: '
                         f'{", ".join(repr(k) for k in table if k)}; empty = {empty})')
    return flag


def world_frame(frame_id: str, what: str = 'a position') -> bool:
    """True for an accepted NED world frame, False for ENU (:data:`WORLD_FRAMES`).

    Raises
    ------
    ValueError
        For any other frame id, naming it and the accepted ones.
    """
    return _frame(WORLD_FRAMES, 'world', frame_id, what, 'map_ned')


def body_frame(frame_id: str, what: str = 'a body vector') -> bool:
    """True for an accepted FRD body frame, False for FLU (:data:`BODY_FRAMES`).

    Raises
    ------
    ValueError
        For any other frame id, naming it and the accepted ones.
    """
    return _frame(BODY_FRAMES, 'body', frame_id, what, 'base_link_frd')


def is_ned(frame_id: str) -> bool:
    """True for a world frame in NED (suffix ``_ned``)."""
    return frame_id.endswith('_ned')


def is_frd(frame_id: str) -> bool:
    """True for a body frame in FRD (suffix ``_frd``)."""
    return frame_id.endswith('_frd')


_ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def euler_of(R) -> tuple[float, float, float]:
    """(phi, theta, psi) zyx of a rotation matrix (Fossen (2.18)): an array or its rows."""
    phi = math.atan2(R[2][1], R[2][2])
    theta = -math.asin(max(-1.0, min(1.0, R[2][0])))
    psi = math.atan2(R[1][0], R[0][0])
    return phi, theta, psi


def attitude_xyzw(x: float, y: float, z: float, w: float, world_ned: bool = True,
                  body_frd: bool = True) -> tuple[float, float, float]:
    """(phi, theta, psi) of ``base_link_frd`` in ``map_ned`` from quaternion components.

    Exact conversion: R_ned_frd = P R_world_body F with P the ENU->NED and F the FRD->FLU
    permutation where the message uses REP-103 frames.
    """
    R = rotation_rows(x, y, z, w)
    if world_ned and body_frd:
        return euler_of(R)          # the rows as floats: no 3x3 array for five entries
    R = np.array(R)
    if not world_ned:
        R = _ENU_TO_NED @ R
    if not body_frd:
        R = R @ _FLU_TO_FRD
    return euler_of(R)


def attitude_ned(q: Any, world_ned: bool, body_frd: bool) -> tuple[float, float, float]:
    """(phi, theta, psi) of ``base_link_frd`` in ``map_ned`` from a quaternion in any frames."""
    return attitude_xyzw(q.x, q.y, q.z, q.w, world_ned, body_frd)


def quat_xyzw(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """Quaternion components (floats, as a message holds them) of zyx Euler angles."""
    return quat_floats(phi, theta, psi)


def attitude_wire(phi: float, theta: float, psi: float) -> tuple[float, float, float]:
    """(phi, theta, psi) as a receiver decodes them from a quaternion in NED/FRD."""
    return attitude_xyzw(*quat_xyzw(phi, theta, psi))


def heading_wire(psi: float, phi: float = 0.0, theta: float = 0.0) -> float:
    """The heading a receiver decodes from an orientation sent as (phi, theta, psi)."""
    if phi == 0.0 == theta and math.copysign(1.0, phi) == 1.0 == math.copysign(1.0, theta):
        return _level_heading_wire(psi)
    return attitude_wire(phi, theta, psi)[2]


def _level_heading_wire(psi: float) -> float:
    """:func:`heading_wire` at roll and pitch +0.0, to the bit (the DP loop's case, twice
    a period): the operations of quat_floats, rotation_rows and euler_of that remain when
    cos(0) = 1 and sin(0) = +0 are put in (x = y = +-0, so x y, x x and y y are +0; the
    +0 added below keeps the sign of a zero sum as there). A sixth of the cost."""
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    z = sy - 0.0 * cy
    w = cy + 0.0 * sy
    n = math.sqrt(z * z + w * w)
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError('quaternion has zero or non-finite norm')
    z, w = z / n, w / n
    return math.atan2(2 * (0.0 + z * w), 1 - 2 * (0.0 + z * z))


def body_vector(x: float, y: float, z: float, body_frd: bool) -> np.ndarray:
    """A body-frame vector in FRD (FLU input has y and z negated)."""
    return np.array([x, y, z]) if body_frd else np.array([x, -y, -z])


def world_position(x: float, y: float, z: float, world_ned: bool) -> np.ndarray:
    """A world position in NED (ENU input is swapped and negated)."""
    return np.array([x, y, z]) if world_ned else np.array([y, x, -z])


def finite(*values: Any) -> bool:
    """True when every number in every argument is finite."""
    try:
        for v in values:
            # a message field is a float (or a list of them): math.isfinite is a tenth of
            # the array check
            if type(v) is float:
                ok = math.isfinite(v)
            elif type(v) is list:
                try:
                    ok = all(map(math.isfinite, v))
                except TypeError:          # not flat numbers: numpy decides
                    ok = np.isfinite(np.asarray(v, dtype=float)).all()
            else:
                ok = np.isfinite(np.asarray(v, dtype=float)).all()
            if not ok:
                return False
        return True
    except (TypeError, ValueError):
        return False


# --------------------------------------------------------------------------- decoders
def odom_to_eta_nu(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    """3-DOF eta = [N, E, psi] and nu = [u, v, r] of an Odometry in any REP-103/NED frames.

    Raises
    ------
    ValueError
        On NaN/Inf, a degenerate quaternion or a frame not in :data:`WORLD_FRAMES` /
        :data:`BODY_FRAMES` (child frame).
    """
    ned = world_frame(msg.header.frame_id, 'an odometry')
    frd = body_frame(msg.child_frame_id, 'an odometry child frame')
    p = msg.pose.pose.position
    _, _, psi = attitude_ned(msg.pose.pose.orientation, ned, frd)
    t = msg.twist.twist
    # world_position and body_vector in floats (no array for two of three components)
    x, y = (p.x, p.y) if ned else (p.y, p.x)
    u, v, r = (t.linear.x, t.linear.y, t.angular.z) if frd else \
        (t.linear.x, -t.linear.y, -t.angular.z)
    if not all(map(math.isfinite, (x, y, psi, u, v, r))):
        raise ValueError('non-finite pose or twist')
    eta = np.array([x, y, psi])
    nu = np.array([u, v, r])
    return eta, nu


def odom_eta(msg: Any) -> np.ndarray:
    """[N, E, psi] of an Odometry (the frame rules of :func:`odom_to_eta_nu`); ValueError if
    not finite."""
    ned = is_ned(msg.header.frame_id)
    frd = is_frd(msg.child_frame_id)
    p = msg.pose.pose.position
    pos = world_position(p.x, p.y, p.z, ned)
    _, _, psi = attitude_ned(msg.pose.pose.orientation, ned, frd)
    eta = np.array([pos[0], pos[1], psi])
    if not finite(eta):
        raise ValueError('non-finite pose')
    return eta


def pose_to_eta(msg: Any) -> np.ndarray:
    """3-DOF [N, E, psi] of a PoseStamped in a frame of :data:`WORLD_FRAMES` (``map_ned``,
    empty, ENU ``map``); ValueError for any other frame (named) or a non-finite pose."""
    ned = world_frame(msg.header.frame_id, 'a pose')
    p = msg.pose.position
    pos = world_position(p.x, p.y, p.z, ned)
    _, _, psi = attitude_ned(msg.pose.orientation, ned, True if ned else False)
    eta = np.array([pos[0], pos[1], psi])
    if not finite(eta):
        raise ValueError('non-finite pose')
    return eta


def wrench_to_tau(msg: Any) -> np.ndarray:
    """6-DOF tau = [X, Y, Z, K, M, N] in FRD of a WrenchStamped (FLU input is converted).

    An empty frame id is taken as ``base_link_frd`` (the stack's own convention); a frame
    not in :data:`BODY_FRAMES` is refused (ValueError naming it).
    """
    frd = body_frame(msg.header.frame_id, 'a force and torque')
    f, t = msg.wrench.force, msg.wrench.torque
    tau = np.concatenate((body_vector(f.x, f.y, f.z, frd), body_vector(t.x, t.y, t.z, frd)))
    if not finite(tau):
        raise ValueError('non-finite force or torque')
    return tau


def bias_from_wrench(msg: Any) -> np.ndarray:
    """Bias b = [N, E, yaw] in NED from a WrenchStamped in ``*_ned`` (or ENU: ``map``, ...).

    An empty frame id is taken as ``map_ned``. Raises ValueError on NaN/Inf or a body frame.
    """
    f, t = msg.wrench.force, msg.wrench.torque
    fid = msg.header.frame_id
    if fid in BODY_FRAMES and fid:
        raise ValueError(f'bias must be given in a world frame (map_ned), got "{fid}"')
    if world_frame(fid, 'a bias'):
        b = np.array([f.x, f.y, t.z])
    else:   # ENU world: swap North/East, yaw counter-clockwise
        b = np.array([f.y, f.x, -t.z])
    if not finite(b):
        raise ValueError('non-finite bias')
    return b


def imu_attitude_rates(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    """(phi, theta, psi) in NED and body rates (p, q, r) in FRD of an Imu message.

    The body frame is the message's frame id (``*_frd`` or REP-103 FLU); the world frame is
    NED for an FRD body and ENU otherwise (REP-145).
    """
    frd = is_frd(msg.header.frame_id)
    att = np.array(attitude_ned(msg.orientation, frd, frd))
    w = msg.angular_velocity
    rates = body_vector(w.x, w.y, w.z, frd)
    if not finite(att, rates):
        raise ValueError('non-finite orientation or angular velocity')
    return att, rates


def fix_to_ned(latitude_deg: float, longitude_deg: float, altitude: float, lat0: float,
               lon0: float, h0: float = 0.0) -> np.ndarray:
    """NED position of a fix (degrees, as NavSatFix holds them) about a datum (radians)."""
    alt = altitude if math.isfinite(altitude) else h0
    return llh_to_ned(math.radians(latitude_deg), math.radians(longitude_deg), alt,
                      lat0, lon0, h0)


def navsat_to_ned(msg: Any, lat0: float, lon0: float, h0: float = 0.0) -> np.ndarray:
    """NED position of a NavSatFix (degrees in the message) about a datum (radians)."""
    if msg.status.status < 0:
        raise ValueError('no fix (status < 0)')
    if not finite(msg.latitude, msg.longitude):
        raise ValueError('non-finite latitude or longitude')
    if abs(msg.latitude) > 90.0 or abs(msg.longitude) > 180.0:
        raise ValueError(f'latitude/longitude out of range: {msg.latitude}, {msg.longitude}')
    return fix_to_ned(msg.latitude, msg.longitude, msg.altitude, lat0, lon0, h0)


# --------------------------------------------------------------------------- encoders
def ned_to_fix(north: float, east: float, altitude: float, lat0: float,
               lon0: float) -> tuple[float, float, float]:
    """(latitude deg, longitude deg, altitude) a GNSS driver reports for an NED position."""
    lat, lon, _ = ned_to_llh(north, east, 0.0, lat0, lon0)
    return math.degrees(lat), math.degrees(lon), altitude


def fix_wire(ne: np.ndarray, altitude: float, lat0: float, lon0: float) -> np.ndarray:
    """The NED position a receiver decodes from a fix sent for ``ne`` (the lat/lon round
    trip is not exact in floating point)."""
    lat, lon, alt = ned_to_fix(ne[0], ne[1], altitude, lat0, lon0)
    return fix_to_ned(lat, lon, alt, lat0, lon0)


#: row-major positions of the (x, y, yaw) block in a 6x6 covariance
_COV6_AT = np.array([6 * i + j for i in DOF3 for j in DOF3])


def covariance6(cov3: np.ndarray | None) -> np.ndarray:
    """6x6 row-major ROS covariance (36 floats) with a 3x3 (x, y, yaw) block placed at
    (0, 1, 5); all zero for None."""
    C = np.zeros(36)
    if cov3 is not None:
        C[_COV6_AT] = np.asarray(cov3, dtype=float).ravel()
    return C


def ned_to_enu(points: Any) -> np.ndarray:
    """World positions in NED as REP-103 ENU: (x, y, z)_enu = (E, N, -D) (shape kept).

    For drawing in RViz's default ``map`` frame; the inverse of :func:`world_position` with
    ``world_ned=False`` (the swap is its own inverse, the sign of z flips).
    """
    p = np.array(points, dtype=float)
    out = p[..., [1, 0, 2]]
    out[..., 2] = 0.0 - out[..., 2]     # 0.0 - z: a surface point stays +0.0, not -0.0
    return out


#: world frame ids without the ``_ned`` suffix (REP-103/REP-105 ENU world frames)
_ENU_WORLD = ('map', 'odom', 'world', 'earth')


def twist_to_nu(msg: Any) -> np.ndarray:
    """Body velocity command nu = [u, v, r] in FRD of a TwistStamped (``dp/velocity_setpoint``).

    linear.x = u (surge), linear.y = v (sway), angular.z = r (yaw rate), SI units, in
    ``base_link_frd`` (an empty frame id is taken as that); a REP-103 FLU body frame such as
    ``base_link`` is converted (v_flu = -v, r_flu = -r). A world frame (``*_ned`` or ENU
    ``map``, ``odom``, ...) is refused: the command is a body velocity.

    Raises
    ------
    ValueError
        On NaN/Inf or a world frame id.
    """
    fid = msg.header.frame_id
    if is_ned(fid) or fid in _ENU_WORLD:
        raise ValueError(f'velocity setpoint must be given in a body frame (base_link_frd), '
                         f'got "{fid}"')
    frd = body_frame(fid, 'a velocity setpoint')
    lin, ang = msg.twist.linear, msg.twist.angular
    v = body_vector(lin.x, lin.y, lin.z, frd)
    w = body_vector(ang.x, ang.y, ang.z, frd)
    nu = np.array([v[0], v[1], w[2]])
    if not finite(nu):
        raise ValueError('non-finite velocity setpoint')
    return nu
