"""Figures of merit of a heading (or depth) step response (pure numpy).

Overshoot, settling time, IAE, actuator RMS and rate RMS, and Koyama's speed-loss criterion
(13.81). Angles go in radians; the functions handle the heading wrap (ssa) when
``angle=True``. Reused by the autopilot tests, the comparison table and later issues (RRD,
path following).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math

import numpy as np

from marine_gnc.core.kinematics import ssa


def _series(t, y) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if t.shape != y.shape:
        raise ValueError(f't and y must have the same length, got {t.size} and {y.size}')
    if t.size < 2:
        raise ValueError('need at least two samples')
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ValueError('time series contains NaN or Inf')
    if np.any(np.diff(t) <= 0):
        raise ValueError('t must be strictly increasing')
    return t, y


def _error(y: np.ndarray, y_final: float, angle: bool) -> np.ndarray:
    return ssa(y - y_final) if angle else y - y_final


def overshoot(t, y, y0: float, y_final: float, angle: bool = False) -> float:
    """Overshoot (%) of a step from ``y0`` to ``y_final``: max excursion past y_final.

    Returns 0 when the response never passes ``y_final``.
    """
    t, y = _series(t, y)
    step = ssa(y_final - y0) if angle else y_final - y0
    if step == 0.0:
        raise ValueError('overshoot needs a non-zero step')
    past = _error(y, y_final, angle) * math.copysign(1.0, step)
    return float(max(0.0, past.max()) / abs(step) * 100.0)


def settling_time(t, y, y_final: float, band: float, t_step: float = 0.0,
                  angle: bool = False) -> float:
    """Time after ``t_step`` from which |y - y_final| stays within ``band`` (inf if never)."""
    t, y = _series(t, y)
    if not band > 0:
        raise ValueError('band must be positive')
    out = np.abs(_error(y, y_final, angle)) > band
    if out[-1]:
        return math.inf
    idx = np.nonzero(out)[0]
    t_in = t[0] if idx.size == 0 else t[idx[-1] + 1]
    return float(max(0.0, t_in - t_step))


def iae(t, e, angle: bool = False) -> float:
    """Integral of the absolute error int |e| dt (trapezoidal)."""
    t, e = _series(t, e)
    e = np.abs(ssa(e) if angle else e)
    return float(np.trapezoid(e, t))


def rms(x) -> float:
    """Root mean square (NaN for no samples)."""
    x = np.asarray(x, dtype=float).ravel()
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


def rate(t, x) -> np.ndarray:
    """Finite-difference rate dx/dt between samples (one shorter than x)."""
    t, x = _series(t, x)
    return np.diff(x) / np.diff(t)


def rate_rms(t, x) -> float:
    """RMS of the finite-difference rate of x (e.g. rudder rate, rad/s)."""
    return rms(rate(t, x))


def koyama(t, e, delta, lambda2: float = 8.0, r=None, lambda1: float = 0.0) -> float:
    """Koyama's speed-loss criterion (13.81) in percent, with (13.89)'s r^2 term optional.

        J = 0.0076 / T int_0^T (e^2 + lambda1 r^2 + lambda2 delta^2) dt

    The factor 0.0076 = 100 (pi/180)^2 / 4 makes J the percentage speed loss with e and delta
    in *degrees* (and r in deg/s); inputs are radians and are converted here.

    Parameters
    ----------
    t : sample times (s); e : heading error (rad); delta : rudder angle (rad).
    lambda2 : rudder weight (Koyama: 8-10). r, lambda1 : yaw rate (rad/s) and its weight.
    """
    t, e = _series(t, e)
    _, delta = _series(t, delta)
    lambda2 = float(lambda2)
    if not lambda2 >= 0:
        raise ValueError('lambda2 must be non-negative')
    f = np.degrees(ssa(e)) ** 2 + lambda2 * np.degrees(delta) ** 2
    if r is not None and lambda1:
        _, r = _series(t, r)
        f = f + float(lambda1) * np.degrees(r) ** 2
    T = t[-1] - t[0]
    return float(0.0076 / T * np.trapezoid(f, t))


@dataclass
class StepMetrics:
    """Figures of a course change (angles in degrees, times in s)."""

    overshoot_pct: float
    settling_time: float
    final_error_deg: float
    max_error_after_settle_deg: float
    iae_deg_s: float
    rudder_rms_deg: float
    rudder_rate_rms_deg_s: float
    rudder_max_deg: float
    rudder_rate_max_deg_s: float
    koyama_pct: float

    def as_dict(self) -> dict:
        return asdict(self)


def step_metrics(t, psi, delta, psi0: float, psi_final: float, band: float = math.radians(0.2),
                 t_step: float = 0.0, lambda2: float = 8.0, psi_d=None) -> StepMetrics:
    """All figures of a heading step from ``psi0`` to ``psi_final`` at ``t_step``.

    IAE and Koyama use the error to the desired heading ``psi_d`` when given (the reference
    model's output), else to the setpoint.
    """
    t, psi = _series(t, psi)
    _, delta = _series(t, delta)
    e_sp = ssa(psi - psi_final)
    e = e_sp if psi_d is None else ssa(psi - _series(t, psi_d)[1])
    ts = settling_time(t, psi, psi_final, band, t_step, angle=True)
    after = t >= t_step + ts if math.isfinite(ts) else np.zeros_like(t, dtype=bool)
    d_rate = rate(t, delta)
    return StepMetrics(
        overshoot_pct=overshoot(t, psi, psi0, psi_final, angle=True),
        settling_time=ts,
        final_error_deg=float(np.degrees(abs(e_sp[-1]))),
        max_error_after_settle_deg=float(np.degrees(np.abs(e_sp[after]).max()))
        if after.any() else math.inf,
        iae_deg_s=float(np.degrees(iae(t, e, angle=True))),
        rudder_rms_deg=float(np.degrees(rms(delta))),
        rudder_rate_rms_deg_s=float(np.degrees(rms(d_rate))),
        rudder_max_deg=float(np.degrees(np.abs(delta).max())),
        rudder_rate_max_deg_s=float(np.degrees(np.abs(d_rate).max())),
        koyama_pct=koyama(t, e, delta, lambda2),
    )
