"""Messages of the node shells: the stamp of a message, publishers that note what they
sent, and the builders of the outgoing messages (odometry, pose, path, wrench).

The decoders of incoming messages are pure and live in :mod:`marine_gnc.core.frames`; the
builders here make rclpy message objects from the core's numpy vectors, in the frames of
:mod:`marine_gnc.core.names` (``map_ned``, ``base_link_frd``).
"""

from __future__ import annotations

from typing import Any, Callable

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped, Quaternion, WrenchStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.publisher import Publisher

from marine_gnc.bags import header_stamp_ns
from marine_gnc.core.frames import covariance6, quat_xyzw
from marine_gnc.core.names import BASE_FRD, MAP_NED


def stamp_reader(msg_type) -> Callable[[Any], int] | None:
    """Function msg -> header stamp (ns) for a type with a header (``/clock``: the clock),
    else None (an unstamped type is not tracked by the lockstep progress)."""
    fields = getattr(msg_type, 'get_fields_and_field_types', lambda: {})()
    if fields.get('header') == 'std_msgs/Header':
        def read(m) -> int:
            st = m.header.stamp
            return st.sec * 1_000_000_000 + st.nanosec
        return read
    if fields.get('clock') == 'builtin_interfaces/Time':
        return lambda m: m.clock.sec * 1_000_000_000 + m.clock.nanosec
    return None


# --------------------------------------------------------------------------- publishers
class NotingPublisher(Publisher):
    """A publisher that keeps the stamp of the newest message it sent (the node's lockstep
    progress report); set up by :meth:`marine_gnc.nodes.gnc_node.GncNode.create_publisher`,
    which gives it ``_gnc_note`` = (the node's sent stamps, its topic, :func:`stamp_reader`
    of its type)."""

    def publish(self, msg) -> None:
        super().publish(msg)
        self.note_sent(msg)

    def note_sent(self, msg) -> None:
        """Record ``msg`` as sent (also called for an intra-process delivery)."""
        sent, topic, read = self._gnc_note
        sent[topic] = header_stamp_ns(msg) if isinstance(msg, bytes) else read(msg)


class KeepingPublisher(NotingPublisher):
    """A :class:`NotingPublisher` that also keeps the newest message it published (for a
    node with ``KEEP_NEWEST``: the simulator sends a lost best-effort one again)."""

    newest = None

    def publish(self, msg) -> None:
        super().publish(msg)
        self.newest = msg


# --------------------------------------------------------------------------- time
def sec_to_stamp(t: float) -> Time:
    """Seconds to a ROS stamp (non-negative)."""
    ns = int(round(max(t, 0.0) * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def diag_level(status: DiagnosticStatus) -> int:
    """Level of a DiagnosticStatus as an int (the field is a byte in Python)."""
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)


# --------------------------------------------------------------------------- builders
def set_quat(q: Quaternion, phi: float, theta: float, psi: float) -> Quaternion:
    """``q`` (a message's own Quaternion field) set to zyx Euler angles (Fossen (2.18)), in
    place: a message comes with its quaternion, and building a second one costs 5 us."""
    q.x, q.y, q.z, q.w = quat_xyzw(phi, theta, psi)
    return q


def quat_msg(phi: float, theta: float, psi: float) -> Quaternion:
    """Quaternion message of zyx Euler angles (Fossen (2.18))."""
    return set_quat(Quaternion(), phi, theta, psi)


def make_odom(eta: np.ndarray, nu: np.ndarray, stamp: Time,
              pose_cov: np.ndarray | None = None, twist_cov: np.ndarray | None = None,
              frame_id: str = MAP_NED, child_frame_id: str = BASE_FRD,
              phi: float = 0.0, theta: float = 0.0) -> Odometry:
    """Odometry of ``base_link_frd`` in ``map_ned`` with body twist nu = (u, v, r)."""
    m = Odometry()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    m.child_frame_id = child_frame_id
    m.pose.pose.position.x = float(eta[0])
    m.pose.pose.position.y = float(eta[1])
    set_quat(m.pose.pose.orientation, phi, theta, float(eta[2]))
    m.twist.twist.linear.x = float(nu[0])
    m.twist.twist.linear.y = float(nu[1])
    m.twist.twist.angular.z = float(nu[2])
    # an array: a list's 36 floats would be converted one by one (the default is zeros)
    if pose_cov is not None:
        m.pose.covariance = covariance6(pose_cov)
    if twist_cov is not None:
        m.twist.covariance = covariance6(twist_cov)
    return m


def make_pose(eta: np.ndarray, stamp: Time, frame_id: str = MAP_NED) -> PoseStamped:
    """PoseStamped of a 3-DOF eta (also used for the WF motion eta_w)."""
    m = PoseStamped()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    m.pose.position.x = float(eta[0])
    m.pose.position.y = float(eta[1])
    set_quat(m.pose.orientation, 0.0, 0.0, float(eta[2]))
    return m


def make_path(route, frame_id: str = MAP_NED) -> Path:
    """nav_msgs/Path of a route of (North, East) waypoints (m, unstamped, heading 0)."""
    msg = Path()
    msg.header.frame_id = frame_id
    for north, east in route:
        ps = PoseStamped()
        ps.header.frame_id = frame_id
        ps.pose.position.x, ps.pose.position.y = float(north), float(east)
        ps.pose.orientation.w = 1.0
        msg.poses.append(ps)
    return msg


def make_wrench(tau: np.ndarray, stamp: Time, frame_id: str = BASE_FRD) -> WrenchStamped:
    """WrenchStamped of a 3-DOF [X, Y, N] or 6-DOF tau."""
    tau = np.asarray(tau, dtype=float).tolist()
    if len(tau) == 3:
        tau = [tau[0], tau[1], 0.0, 0.0, 0.0, tau[2]]
    m = WrenchStamped()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    (m.wrench.force.x, m.wrench.force.y, m.wrench.force.z,
     m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z) = tau
    return m
