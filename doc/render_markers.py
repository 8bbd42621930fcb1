"""Render ``doc/img/markers.png`` from the markers the ``visualization`` node publishes.

Two views, each from the node running as its own process and subscribed to here
(``visualization/markers_enu``, frame ``map``: x East, y North, so North is up):

- DP: the golden DP demo bag (``test/data/golden/dp_demo_pid_bag``, supply vessel, PID) replayed
  by ``bag_player``: estimated and true hull, setpoint, thrust per actuator.
- Route: the CyberShip II S-path of Section 13.3.12 closed across processes in lockstep
  (``simulator``, ``autopilot`` with ``los_backstepping``, ``los_guidance`` with the
  enclosure law, the settings of ``test/support/golden.py``): route, active leg, LOS point and the
  hull; the grey trail is the true hull centre of the marker arrays received.

Every shape drawn is a marker of the last array received (the trail excepted). Run from the
repository root::

    PYTHONPATH=$PWD .venv/bin/python doc/render_markers.py [--out doc/img/markers.png]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
import tempfile
import time

import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(REPO), str(REPO / 'test')]

from marine_gnc.loops import markers as viz  # noqa: E402
from marine_gnc.core.config import load_yaml, resolve  # noqa: E402

BAG = REPO / 'test' / 'data' / 'golden' / 'dp_demo_pid_bag'


def _rgba(m):
    return (m.color.r, m.color.g, m.color.b, m.color.a)


def draw(ax, arr, scale: float = 1.0) -> None:
    """Draw one MarkerArray (ENU points) with matplotlib, marker by marker."""
    from visualization_msgs.msg import Marker
    for m in arr.markers:
        if m.action != Marker.ADD:
            continue
        pts = np.array([(p.x, p.y) for p in m.points]) if m.points else None
        col = _rgba(m)
        if m.type == Marker.LINE_STRIP:
            ax.plot(pts[:, 0], pts[:, 1], '-', color=col,
                    lw=3.0 if m.ns == 'route/active_leg' else 1.6,
                    label=m.ns, zorder=3 if m.ns.startswith('hull') else 2)
        elif m.type == Marker.LINE_LIST:
            for a, b in zip(pts[0::2], pts[1::2]):
                ax.plot([a[0], b[0]], [a[1], b[1]], ':', color=col, lw=1.2)
        elif m.type == Marker.SPHERE_LIST:
            ax.plot(pts[:, 0], pts[:, 1], 'o', color=col, ms=4, label=m.ns)
        elif m.type == Marker.SPHERE:
            ax.plot(m.pose.position.x, m.pose.position.y, 'o', color=col, ms=7,
                    label=m.ns, zorder=4)
        elif m.type == Marker.ARROW:
            (x0, y0), (x1, y1) = pts
            ax.annotate('', xy=(x1, y1), xytext=(x0, y0), zorder=5,
                        arrowprops=dict(arrowstyle='-|>', color=col, lw=1.8,
                                        mutation_scale=10 * scale))
            ax.plot([], [], '-', color=col, label='thrust')


def _legend(ax) -> None:
    h, labels = ax.get_legend_handles_labels()
    keep = {}
    for hh, ll in zip(h, labels):
        keep.setdefault(ll, hh)
    ax.legend(keep.values(), keep.keys(), loc='best', fontsize=7, framealpha=0.85)


def _thrust_drawn(arr) -> float:
    """Total length of the thrust arrows of an array (m)."""
    return sum(math.dist((m.points[0].x, m.points[0].y), (m.points[1].x, m.points[1].y))
               for m in arr.markers if m.ns == 'thrust' and len(m.points) == 2)


def dp_view(domain: int, tmp: Path):
    """The DP bag replayed into the node; the marker array with the most thrust drawn
    (``thrust_arrow_length`` 1 L at the largest max thrust, 655 kN)."""
    from visualization_msgs.msg import MarkerArray
    from marine_gnc.nodes import common as c
    from support.rosutil import Probe, start_node, stop
    tmp.mkdir(parents=True, exist_ok=True)
    probe = Probe(domain, 'render_dp')
    probe.listen(MarkerArray, viz.MARKERS_ENU, c.RELIABLE_QOS)
    node = start_node('visualization', {'vessel': 'supply_vessel', 'use_sim_time': True,
                                        'thrust_arrow_length': 1.0, 'stale_after': 0.0},
                      tmp)
    try:
        assert probe.spin_until(lambda: 'visualization' in probe.node.get_node_names(), 60.0)
        player = start_node('bag_player', {
            'bag': str(BAG), 'rate': 4.0, 'publish_clock': True,
            'topics': ['state/odom', 'ground_truth/odom', 'dp/setpoint', 'actuators/command'],
            'wait_for_subscribers': 30.0, 'start_delay': 1.0}, tmp)
        t_end = time.monotonic() + 120.0
        while player.poll() is None and time.monotonic() < t_end:
            probe.spin_for(0.2)
        probe.spin_for(0.5)
        stop(player)
        arrays = [a for a in probe.msgs.get(viz.MARKERS_ENU, [])
                  if {'thrust', 'hull/true', 'hull/estimate', 'setpoint'} <=
                  {m.ns for m in a.markers}]
        assert arrays, node.log_path.read_text()[-2000:]
        return max(arrays, key=_thrust_drawn)
    finally:
        stop(node)
        probe.close()


def route_view(domain: int, tmp: Path, t_end: float = 110.0):
    """The CS2 S-path across processes in lockstep; (last array, trail of true centres)."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMsg
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from visualization_msgs.msg import MarkerArray
    from support import golden
    from marine_gnc.nodes import common as c
    from support.rosutil import Probe, start_node, stop
    tmp.mkdir(parents=True, exist_ok=True)
    loop = golden.LOOPS['cs2_spath']
    params = {n: dict(p) for n, p in loop['nodes'].items()}
    route = params['los_guidance'].pop('waypoints')       # published on the topic instead
    s = load_yaml(resolve('scenarios', 'cs2_spath'))
    params['visualization'] = {'vessel': s['vessel'], 'use_sim_time': True}
    procs = {n: start_node(n, p, tmp, remap=loop['remap'].get(n)) for n, p in params.items()}
    probe = Probe(domain, 'render_route', use_sim_time=True)
    probe.listen(MarkerArray, viz.MARKERS_ENU, c.RELIABLE_QOS)
    pub = probe.node.create_publisher(PathMsg, c.WAYPOINTS, c.LATCHED_QOS)
    msg = PathMsg()
    msg.header.frame_id = 'map_ned'
    for n, e in zip(route[0::2], route[1::2]):
        ps = PoseStamped()
        ps.pose.position.x, ps.pose.position.y = n, e
        ps.pose.orientation.w = 1.0
        msg.poses.append(ps)
    try:
        names = set(params)
        assert probe.spin_until(lambda: names <= set(probe.node.get_node_names())
                                and pub.get_subscription_count() >= 3, 90.0), \
            {n: p.log_path.read_text()[-800:] for n, p in procs.items()}
        pub.publish(msg)
        probe.spin_for(1.5)
        client = AsyncParameterClient(probe.node, 'simulator')
        assert client.wait_for_services(timeout_sec=30.0)
        fut = client.set_parameters([Parameter('paused', value=False)])
        assert probe.spin_until(fut.done, 10.0)
        wall = time.monotonic() + 600.0
        while time.monotonic() < wall and probe.node.get_clock().now().nanoseconds < t_end * 1e9:
            probe.spin_for(0.2)
        arrays = probe.msgs.get(viz.MARKERS_ENU, [])
        trail = []
        for a in arrays:
            for m in a.markers:
                if m.ns == 'hull/true' and m.points:
                    trail.append(viz.hull_centre(np.array([(p.x, p.y) for p in m.points])))
        full = [a for a in arrays if {'los/point', 'route/active_leg', 'hull/true'} <=
                {m.ns for m in a.markers}]
        assert full, {n: p.log_path.read_text()[-1500:] for n, p in procs.items()}
        return full[-1], np.array(trail)
    finally:
        for p in procs.values():
            stop(p)
        probe.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--out', default=str(REPO / 'doc' / 'img' / 'markers.png'))
    ap.add_argument('--domain', type=int, default=0, help='ROS_DOMAIN_ID (0: from the '
                    'test fixtures\' free-domain lock)')
    ap.add_argument('--route-time', type=float, default=110.0,
                    help='simulated seconds of the S-path before the snapshot')
    a = ap.parse_args(argv)
    import os
    if a.domain:
        os.environ['ROS_DOMAIN_ID'] = str(a.domain)
        domain = a.domain
    else:
        import conftest
        domain = conftest.DOMAIN_ID
    tmp = Path(tempfile.mkdtemp(prefix='render_markers_'))
    dp = dp_view(domain, tmp / 'dp')
    rt, trail = route_view(domain, tmp / 'route', a.route_time)

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11.5, 6.5))
    draw(ax1, dp)
    ax1.set_title('DP: supply vessel, golden DP demo bag replayed\nestimated (blue) and true '
                  '(green) hull, setpoint (orange),\nthrust per actuator (red, 1 L at 655 kN)',
                  fontsize=9)
    ax2.plot(trail[:, 0], trail[:, 1], '-', color='0.8', lw=1.0, label='true track (trail)')
    draw(ax2, rt, scale=0.6)
    ax2.set_title('Route: CyberShip II S-path, enclosure LOS, lockstep\nroute, active leg '
                  '(yellow), LOS point and line (magenta),\ntrue hull (green), its trail '
                  '(light grey)', fontsize=9)
    for ax in (ax1, ax2):
        ax.set_aspect('equal')
        ax.grid(True, alpha=0.3)
        ax.set_xlabel('x = East (m), frame map (ENU copy)')
        ax.set_ylabel('y = North (m)')
        _legend(ax)
    t_dp, t_rt = (x.markers[0].header.stamp for x in (dp, rt))
    fig.suptitle('visualization/markers_enu as published by the visualization node, '
                 'rendered with matplotlib (DP view at t = '
                 f'{t_dp.sec + t_dp.nanosec * 1e-9:.1f} s, route view at t = '
                 f'{t_rt.sec + t_rt.nanosec * 1e-9:.1f} s)', fontsize=10)
    fig.tight_layout()
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(f'wrote {a.out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
