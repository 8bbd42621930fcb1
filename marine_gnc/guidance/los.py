"""Line-of-sight (LOS) guidance for straight-line paths between waypoints (Fossen Section 10.3.2,
Section 13.3.12).

For the active leg from waypoint ``p_k`` to ``p_{k+1}`` with path-tangential angle

    alpha_k = atan2(y_{k+1} - y_k, x_{k+1} - x_k)

the along-track distance ``s`` and the cross-track error ``e`` of the craft at p = [x, y] are

    [s, e]^T = R(alpha_k)^T (p - p_k)                                         (10.55)

(``e`` > 0: the craft is to starboard of the path, looking along it). Three steering laws give
the desired course chi_d:

* lookahead-based: chi_d = alpha_k + atan(-e / Delta)                    (10.57)-(10.58)
* enclosure-based: p_los is the intersection of a circle of radius R about the craft with the
  path, ahead of the craft; chi_d = atan2(y_los - y, x_los - x)                      (13.536)
  (the same as lookahead-based with Delta = sqrt(R^2 - e^2))
* integral LOS (Borhaug, Pavlov & Pettersen 2008; Fossen (2021) (12.111)-(12.112)):

      chi_d = alpha_k - atan((e + sigma e_int) / Delta)
      e_int_dot = Delta e / (Delta^2 + (e + sigma e_int)^2)

  whose integral state builds the crab angle that cancels current-induced drift when the
  output is used as a *heading* setpoint (psi_d = chi_d - beta).

Waypoint switching: circle of acceptance (|p_{k+1} - p| <= R_accept), along-track distance
(s >= leg length - margin: the craft passed the normal through the waypoint), or either.

Routes are cleaned and checked by :func:`clean_route`; a :class:`LosGuidance` holds one
immutable :class:`Route`, and :meth:`LosGuidance.set_route` swaps it in one assignment, so a
new route replaces the old one atomically.

Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from marine_gnc.core.kinematics import ssa
from marine_gnc.core.validation import positive_finite

METHODS = ('lookahead', 'enclosure', 'ilos')
SWITCHING = ('circle', 'along_track', 'both')

#: consecutive waypoints closer than this (m) are one waypoint
DUPLICATE_TOL = 1e-6


def clean_route(waypoints, start=None, tol: float = DUPLICATE_TOL) -> tuple[np.ndarray, list]:
    """Check and clean a route.

    Parameters
    ----------
    waypoints : array_like, shape (n, 2)
        [North, East] of each waypoint (m).
    start : array_like, shape (2,), optional
        Current craft position; when given it is prepended, so the first leg runs from the
        craft to the first waypoint (and a single waypoint is a valid route).
    tol : float
        Consecutive waypoints closer than this (m) are merged.

    Returns
    -------
    points : numpy.ndarray, shape (m, 2)
        The cleaned route (with ``start`` first when given).
    notes : list of str
        What was cleaned, for the log.

    Raises
    ------
    ValueError
        Empty route, wrong shape, NaN/Inf coordinates (the whole route is refused: a
        waypoint cannot be guessed), or fewer than two distinct points.
    """
    try:
        wp = np.asarray(waypoints, dtype=float)
    except (TypeError, ValueError):
        raise ValueError('route must be numeric [[north, east], ...]') from None
    if wp.size == 0:
        raise ValueError('empty route')
    if wp.ndim != 2 or wp.shape[1] != 2:
        raise ValueError(f'route must have shape (n, 2) [north, east], got {wp.shape}')
    bad = np.flatnonzero(~np.all(np.isfinite(wp), axis=1))
    if bad.size:
        raise ValueError(f'non-finite coordinates in waypoint(s) {bad.tolist()} (0-based)')
    notes = []
    if start is not None:
        s = np.asarray(start, dtype=float).reshape(-1)
        if s.shape != (2,) or not np.all(np.isfinite(s)):
            raise ValueError(f'start position must be 2 finite numbers, got {start!r}')
        wp = np.vstack((s, wp))
    keep = [0]
    for i in range(1, len(wp)):
        if np.hypot(*(wp[i] - wp[keep[-1]])) <= tol:
            notes.append(f'waypoint {i - (start is not None)} repeats the previous one: dropped')
        else:
            keep.append(i)
    wp = wp[keep]
    if len(wp) < 2:
        what = 'the start position' if start is not None else 'a second waypoint'
        raise ValueError(f'route needs at least two distinct points (only one left; add '
                         f'{what})')
    return wp, notes


@dataclass(frozen=True)
class Route:
    """An immutable cleaned route: points (m, 2) and per-leg angle and length."""

    points: np.ndarray
    alpha: np.ndarray = field(init=False)
    length: np.ndarray = field(init=False)
    #: number of points that came from the start position (0 or 1)
    n_start: int = 0

    def __post_init__(self):
        d = np.diff(self.points, axis=0)
        object.__setattr__(self, 'alpha', np.arctan2(d[:, 1], d[:, 0]))
        object.__setattr__(self, 'length', np.hypot(d[:, 0], d[:, 1]))
        self.points.setflags(write=False)

    @property
    def n_legs(self) -> int:
        """Number of straight legs."""
        return len(self.points) - 1


@dataclass
class LosOutput:
    """One guidance step.

    Attributes
    ----------
    chi_d : float
        Desired course (rad) from the steering law; use as heading setpoint psi_d.
    cross_track : float
        e (m), positive to starboard of the path.
    along_track : float
        s (m) along the active leg from its start.
    remaining : float
        Along-track distance left to the active target waypoint (m).
    leg : int
        Active leg index (0-based, leg k goes from point k to point k+1 of the route).
    target : int
        Index of the target waypoint in the user's waypoint list (0-based).
    finished : bool
        The last waypoint was reached; the craft keeps the course of the last leg.
    switched : bool
        A waypoint was reached at this step.
    delta : float
        Lookahead distance used (m).
    """

    chi_d: float
    cross_track: float
    along_track: float
    remaining: float
    leg: int
    target: int
    finished: bool
    switched: bool
    delta: float


def track_errors(p: np.ndarray, p_k: np.ndarray, alpha: float) -> tuple[float, float]:
    """Along-track s and cross-track e of position p for a leg starting at p_k (10.55)."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    dx, dy = p[0] - p_k[0], p[1] - p_k[1]
    return float(ca * dx + sa * dy), float(-sa * dx + ca * dy)


class LosGuidance:
    """LOS guidance along a route of waypoints with switching (Fossen Section 10.3.2).

    Parameters
    ----------
    method : str
        ``lookahead``, ``enclosure`` (13.536) or ``ilos`` (integral LOS).
    lookahead : float
        Delta (m) of the lookahead and ILOS laws, > 0.
    radius : float
        Enclosing circle radius R (m) of the enclosure-based law, > 0.
    acceptance_radius : float
        Circle of acceptance R_accept (m), > 0.
    switching : str
        ``circle``, ``along_track`` or ``both`` (either criterion).
    along_track_margin : float
        Along-track switching when s >= leg length - margin (m, >= 0).
    sigma : float
        ILOS integral gain (>= 0; 0 gives plain lookahead LOS).
    e_int_max : float
        Bound on the ILOS integral state (m) against wind-up in large transients.

    Examples
    --------
    >>> g = LosGuidance(method='lookahead', lookahead=2.0, acceptance_radius=1.0)
    >>> notes = g.set_route([[0.0, 0.0], [10.0, 0.0]])
    >>> out = g.update(np.array([0.0, 1.0]), dt=0.1)
    >>> round(out.cross_track, 3), round(out.chi_d, 4)
    (1.0, -0.4636)
    """

    def __init__(self, method: str = 'lookahead', lookahead: float = 2.0,
                 radius: float | None = None, acceptance_radius: float = 1.0,
                 switching: str = 'circle', along_track_margin: float = 0.0,
                 sigma: float = 0.0, e_int_max: float = math.inf):
        self.configure(method=method, lookahead=lookahead,
                       radius=lookahead if radius is None else radius,
                       acceptance_radius=acceptance_radius, switching=switching,
                       along_track_margin=along_track_margin, sigma=sigma,
                       e_int_max=e_int_max)
        self.route: Route | None = None
        self.leg = 0
        self.finished = False
        self.e_int = 0.0

    def configure(self, method=None, lookahead=None, radius=None, acceptance_radius=None,
                  switching=None, along_track_margin=None, sigma=None, e_int_max=None) -> None:
        """Change parameters (all checked first; ValueError names the bad one)."""
        cur = getattr(self, '_cfg', {})
        new = dict(cur)
        for k, v in (('method', method), ('lookahead', lookahead), ('radius', radius),
                     ('acceptance_radius', acceptance_radius), ('switching', switching),
                     ('along_track_margin', along_track_margin), ('sigma', sigma),
                     ('e_int_max', e_int_max)):
            if v is not None:
                new[k] = v
        if new['method'] not in METHODS:
            raise ValueError(f'method must be one of {METHODS}, got {new["method"]!r}')
        if new['switching'] not in SWITCHING:
            raise ValueError(f'switching must be one of {SWITCHING}, got {new["switching"]!r}')
        for k in ('lookahead', 'radius', 'acceptance_radius'):
            new[k] = positive_finite(k, new[k])
        for k in ('along_track_margin', 'sigma'):
            new[k] = float(new[k])
            if not (math.isfinite(new[k]) and new[k] >= 0.0):
                raise ValueError(f'{k} must be >= 0 and finite, got {new[k]}')
        new['e_int_max'] = float(new['e_int_max'])
        if not new['e_int_max'] > 0.0:
            raise ValueError(f'e_int_max must be > 0, got {new["e_int_max"]}')
        self._cfg = new
        for k, v in new.items():
            setattr(self, k, v)

    # ------------------------------------------------------------------ route
    def set_route(self, waypoints, start=None) -> list:
        """Replace the route atomically (validated first; the old route stays on error).

        Returns the cleaning notes of :func:`clean_route`. Resets leg, ILOS state and the
        finished flag.
        """
        pts, notes = clean_route(waypoints, start)
        route = Route(pts, n_start=0 if start is None else 1)
        # single assignments: a reader never sees a half-built route
        self.route, self.leg, self.finished, self.e_int = route, 0, False, 0.0
        return notes

    def clear(self) -> None:
        """Drop the route."""
        self.route, self.leg, self.finished, self.e_int = None, 0, False, 0.0

    def target_index(self, leg: int | None = None) -> int:
        """Index in the user's waypoint list of the target of ``leg`` (default active)."""
        leg = self.leg if leg is None else leg
        return leg + 1 - self.route.n_start

    # ------------------------------------------------------------------ steering
    def _lookahead(self, e: float) -> float:
        if self.method == 'enclosure':
            # (13.536): circle of radius R about the craft meets the path Delta ahead of the
            # projection; with |e| >= R there is no intersection and the craft steers
            # towards the path at 0.2 R lookahead (about 79 deg to the path)
            R = self.radius
            return math.sqrt(max(R * R - e * e, (0.2 * R) ** 2))
        return self.lookahead

    def _reached(self, p: np.ndarray, s: float, leg: int) -> bool:
        r = self.route
        circle = math.hypot(*(r.points[leg + 1] - p)) <= self.acceptance_radius
        along = s >= r.length[leg] - self.along_track_margin
        if self.switching == 'circle':
            return circle
        if self.switching == 'along_track':
            return along
        return circle or along

    def update(self, p, dt: float = 0.0) -> LosOutput:
        """One guidance step at craft position p = [North, East].

        Parameters
        ----------
        p : array_like, shape (2,)
            Position (m), finite.
        dt : float
            Time since the previous call (s, >= 0); integrates the ILOS state.

        Raises
        ------
        ValueError
            No route, or a non-finite position / dt.
        """
        if self.route is None:
            raise ValueError('no route')
        p = np.asarray(p, dtype=float).reshape(-1)[:2]
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise ValueError(f'position must be 2 finite numbers, got {p}')
        if not (math.isfinite(dt) and dt >= 0.0):
            raise ValueError(f'dt must be >= 0 and finite, got {dt}')
        r = self.route
        switched = False
        s, e = track_errors(p, r.points[self.leg], r.alpha[self.leg])
        while not self.finished and self._reached(p, s, self.leg):
            switched = True
            if self.leg + 1 >= r.n_legs:
                self.finished = True     # keep the last leg: hold its course past the end
            else:
                self.leg += 1
                self.e_int = 0.0         # the crab angle differs per leg direction
                s, e = track_errors(p, r.points[self.leg], r.alpha[self.leg])
        alpha = r.alpha[self.leg]
        delta = self._lookahead(e)
        if self.method == 'ilos' and self.sigma > 0.0:
            ee = e + self.sigma * self.e_int
            chi_d = alpha - math.atan(ee / delta)
            self.e_int += dt * delta * e / (delta * delta + ee * ee)
            self.e_int = max(-self.e_int_max, min(self.e_int_max, self.e_int))
        else:
            chi_d = alpha - math.atan(e / delta)
        return LosOutput(chi_d=float(ssa(chi_d)), cross_track=e, along_track=s,
                         remaining=float(r.length[self.leg] - s), leg=self.leg,
                         target=self.target_index(), finished=self.finished,
                         switched=switched, delta=delta)
