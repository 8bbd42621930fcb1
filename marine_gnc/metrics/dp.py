"""Figures of merit of a run (pure numpy/scipy): DP errors, observer errors, WF power, limits.

The scenario runner and the tests compute their numbers here, from time series sampled by
stamp, so a summary can be recomputed from recorded data.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import welch

from marine_gnc.core.kinematics import ssa


def window_mask(t: np.ndarray, start: float, end: float) -> np.ndarray:
    """Boolean mask of samples with start <= t <= end."""
    t = np.asarray(t)
    return (t >= start) & (t <= end)


def percentile(x: np.ndarray, q: float) -> float:
    """q-th percentile of x (NaN for an empty array)."""
    x = np.asarray(x, dtype=float)
    return float(np.percentile(x, q)) if x.size else math.nan


def rms(x: np.ndarray) -> float:
    """Root mean square (NaN for an empty array)."""
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


def position_error(eta: np.ndarray, eta_ref: np.ndarray) -> np.ndarray:
    """Horizontal distance |p - p_ref| per sample (eta rows [N, E, psi])."""
    d = np.asarray(eta)[:, :2] - np.asarray(eta_ref)[:, :2]
    return np.hypot(d[:, 0], d[:, 1])


def heading_error(eta: np.ndarray, eta_ref: np.ndarray) -> np.ndarray:
    """|ssa(psi - psi_ref)| per sample (rad)."""
    return np.abs(ssa(np.asarray(eta)[:, 2] - np.asarray(eta_ref)[:, 2]))


def band_power(x: np.ndarray, fs: float, w0: float, rel_band: float = 0.3) -> float:
    """Power of x in the band w0 (1 +- rel_band) (rad/s) from a Welch PSD of the detrended x."""
    x = np.asarray(x, dtype=float)
    if x.size < 64:
        return math.nan
    nper = min(x.size, max(64, int(fs * 120.0)))
    f, pxx = welch(x, fs=fs, nperseg=nper, detrend='linear')
    w = 2.0 * math.pi * f
    band = (w >= w0 * (1 - rel_band)) & (w <= w0 * (1 + rel_band))
    return float(np.trapezoid(pxx[band], f[band])) if band.any() else math.nan


def wf_power_ratio(estimate: np.ndarray, measurement: np.ndarray, fs: float,
                   w0: float, rel_band: float = 0.3) -> float:
    """Ratio of the estimate's power near the wave peak to the measurement's (same samples)."""
    pm = band_power(measurement, fs, w0, rel_band)
    pe = band_power(estimate, fs, w0, rel_band)
    return pe / pm if pm > 0 else math.nan


def limits_violations(thrust: np.ndarray, angle: np.ndarray, t: np.ndarray, layout,
                      tol: float = 1e-6) -> dict:
    """Count samples where commanded thrust or azimuth slew exceed the actuators' limits.

    Parameters
    ----------
    thrust, angle : numpy.ndarray
        Commands, one row per sample, one column per actuator (layout order).
    t : numpy.ndarray
        Stamps (s).
    layout : ThrusterLayout
    """
    thrust = np.asarray(thrust, dtype=float)
    angle = np.asarray(angle, dtype=float)
    out = {'magnitude': 0, 'rate': 0, 'slew': 0, 'max_utilization': 0.0}
    if thrust.size == 0:
        return out
    dt = np.diff(t)
    for i, th in enumerate(layout.thrusters):
        f = thrust[:, i]
        out['magnitude'] += int(np.sum((f > th.max_thrust * (1 + tol))
                                       | (f < th.min_thrust - th.max_thrust * tol)))
        out['max_utilization'] = max(out['max_utilization'],
                                     float(np.max(np.abs(f)) / th.max_thrust))
        ok = dt > 0
        rate = np.abs(np.diff(f))[ok] / dt[ok]
        out['rate'] += int(np.sum(rate > th.rate_limit * (1 + 1e-3) + 1e-6))
        if th.kind == 'azimuth':
            slew = np.abs(ssa(np.diff(angle[:, i])))[ok] / dt[ok]
            out['slew'] += int(np.sum(slew > th.max_angle_rate * (1 + 1e-3) + 1e-9))
    return out
