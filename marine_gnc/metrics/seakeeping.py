"""Seakeeping figures of merit of Section 13.1.5: roll reduction, operability, motion sickness.

Pure numpy/scipy (matplotlib only inside :func:`plot_roll_damping`, Agg backend).

- :func:`roll_reduction` (13.135) from the standard deviation of roll rate with RRD off/on,
- :func:`operability` with the criteria of Table 13.2 (Faltinsen, 1990),
- :func:`iso_msi` / :func:`iso_msi_curves`, the ISO 2631-3 10 % MSI curves (13.147)
  (MSS ``ISOmsi``),
- :func:`hm_msi`, the O'Hanlon-McCauley MSI (13.148)-(13.150) (MSS ``HMmsi``), and
  :func:`erf_book`, the book's scaling of erf.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.special import ndtr

G = 9.81


def _series(name: str, x) -> np.ndarray:
    x = np.asarray(x, dtype=float).ravel()
    if x.size < 2:
        raise ValueError(f'{name} needs at least 2 samples')
    if not np.all(np.isfinite(x)):
        raise ValueError(f'{name} contains NaN or Inf')
    return x


def roll_reduction(sigma_ap: float, sigma_rrd: float) -> float:
    """Roll reduction (sigma_AP - sigma_RRD) / sigma_AP x 100 % (13.135)."""
    if not (math.isfinite(sigma_ap) and sigma_ap > 0 and math.isfinite(sigma_rrd)
            and sigma_rrd >= 0):
        raise ValueError('sigma_ap must be positive and sigma_rrd >= 0 (finite)')
    return 100.0 * (sigma_ap - sigma_rrd) / sigma_ap


def roll_reduction_from_series(p_ap, p_rrd) -> tuple[float, float, float]:
    """(sigma_AP, sigma_RRD, roll reduction %) from roll-rate records with RRD off and on."""
    s_ap = float(np.std(_series('p_ap', p_ap)))
    s_rrd = float(np.std(_series('p_rrd', p_rrd)))
    return s_ap, s_rrd, roll_reduction(s_ap, s_rrd)


class Criterion(NamedTuple):
    """One row of Table 13.2: RMS limits and the work they permit."""

    vertical_acc_g: float   #: RMS vertical acceleration limit (g)
    lateral_acc_g: float    #: RMS lateral acceleration limit (g)
    roll_deg: float         #: RMS roll angle limit (deg)
    work: str


#: Table 13.2, Criteria for effectiveness of the crew (Faltinsen, 1990).
TABLE_13_2 = (
    Criterion(0.20, 0.10, 6.0, 'Light manual work'),
    Criterion(0.15, 0.07, 4.0, 'Heavy manual work'),
    Criterion(0.10, 0.05, 3.0, 'Intellectual work'),
    Criterion(0.05, 0.04, 2.5, 'Transit passengers'),
    Criterion(0.02, 0.03, 2.0, 'Cruise liner'),
)


def operability(roll_rms: float | None = None, vertical_acc_rms: float | None = None,
                lateral_acc_rms: float | None = None, g: float = G) -> list[str]:
    """Kinds of work of Table 13.2 that a run permits (every given RMS within the limit).

    Parameters
    ----------
    roll_rms : RMS roll angle (rad); vertical_acc_rms, lateral_acc_rms : RMS accelerations
    (m/s^2). A figure left as None is not checked. Returns the descriptions, in table order.
    """
    given = [v for v in (roll_rms, vertical_acc_rms, lateral_acc_rms) if v is not None]
    if not given:
        raise ValueError('give at least one of roll_rms, vertical_acc_rms, lateral_acc_rms')
    if not all(math.isfinite(v) and v >= 0 for v in given):
        raise ValueError('RMS values must be finite and >= 0')
    out = []
    for c in TABLE_13_2:
        ok = True
        if roll_rms is not None:
            ok &= math.degrees(roll_rms) <= c.roll_deg
        if vertical_acc_rms is not None:
            ok &= vertical_acc_rms <= c.vertical_acc_g * g
        if lateral_acc_rms is not None:
            ok &= lateral_acc_rms <= c.lateral_acc_g * g
        if ok:
            out.append(c.work)
    return out


def rms(x) -> float:
    """Root mean square of a record."""
    x = _series('x', x)
    return float(np.sqrt(np.mean(x * x)))


# --------------------------------------------------------------------------- MSI
def iso_msi(t_hours, omega_e) -> np.ndarray:
    """ISO 2631-3 heave acceleration a_z (m/s^2) for 10 % MSI (13.147).

    a_z = 0.5 sqrt(2 / t) for 0.1 Hz < f <= 0.315 Hz and 0.5 sqrt(2 / t) 6.8837 f^1.67 for
    0.315 Hz <= f <= 0.63 Hz, f = omega_e / (2 pi); t is the exposure time in hours.

    Raises
    ------
    ValueError
        t <= 0 or a frequency outside 0.1-0.63 Hz (where the curves are not defined).
    """
    t = np.asarray(t_hours, dtype=float)
    w = np.asarray(omega_e, dtype=float)
    if not np.all(np.isfinite(t)) or np.any(t <= 0):
        raise ValueError('exposure time t (hours) must be positive and finite')
    f = w / (2.0 * math.pi)
    if not np.all(np.isfinite(f)) or np.any(f <= 0.1) or np.any(f > 0.63 + 1e-12):
        raise ValueError('omega_e must be in 0.1 Hz < f <= 0.63 Hz (0.628..3.958 rad/s)')
    base = 0.5 * np.sqrt(2.0 / t)
    return np.where(f <= 0.315, base, base * 6.8837 * f ** 1.67)


def iso_msi_curves(t_hours: float, n: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """(a_z, omega_e) along one ISO curve (13.147) for exposure time t, as MSS ``ISOmsi``."""
    w = 2.0 * math.pi * np.linspace(0.1, 0.63, n + 1)[1:]
    return iso_msi(t_hours, w), w


def erf_book(x) -> np.ndarray:
    """The book's erf (13.150): 1/sqrt(2 pi) int_0^x exp(-z^2/2) dz = Phi(x) - 1/2.

    It is the standard normal integral from 0, *not* Matlab's/scipy's erf (which is
    2/sqrt(pi) int_0^x exp(-z^2) dz = 2 (Phi(x sqrt 2) - 1/2)).
    """
    return ndtr(np.asarray(x, dtype=float)) - 0.5


def mu_msi(omega_e) -> np.ndarray:
    """mu_MSI = -0.819 + 2.32 (log10 omega_e)^2 (13.149)."""
    w = np.asarray(omega_e, dtype=float)
    if not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ValueError('omega_e must be positive and finite')
    return -0.819 + 2.32 * np.log10(w) ** 2


def hm_msi(a_z, omega_e, g: float = G) -> np.ndarray:
    """O'Hanlon-McCauley MSI (%) for a two-hour exposure (13.148)-(13.150).

    MSI = 100 [0.5 + erf_book((log10(a_z / g) - mu_MSI) / 0.4)]; the book's +- signs of
    (13.148) with erf_book(-x) = -erf_book(x) give the same value on either branch.
    a_z is the RMS heave acceleration (m/s^2), omega_e the encounter frequency (rad/s).
    """
    a = np.asarray(a_z, dtype=float)
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError('a_z must be positive and finite')
    return 100.0 * (0.5 + erf_book((np.log10(a / g) - mu_msi(omega_e)) / 0.4))


# --------------------------------------------------------------------------- plots
def _save(fig, plt, path: str | Path) -> Path:
    """Lay out ``fig``, write it as a PNG at ``path`` (folders made) and close it."""
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_roll_damping(path: str | Path, t, runs: dict, title: str = 'Rudder-roll damping'
                      ) -> Path:
    """Plot roll angle, roll rate, heading error and rudder of runs (RRD off/on, fins, ...).

    ``runs`` maps a label to a dict with arrays 'phi', 'p', 'psi_err', 'delta' (rad) sampled
    at ``t``; missing keys are skipped. Writes a PNG (matplotlib, Agg) and returns its path.
    """
    import matplotlib  # lazy: matplotlib only for the plot
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # lazy: matplotlib only for the plot

    keys = (('phi', 'roll phi (deg)'), ('p', 'roll rate p (deg/s)'),
            ('psi_err', 'heading error (deg)'), ('delta', 'rudder (deg)'))
    fig, axes = plt.subplots(len(keys), 1, sharex=True, figsize=(9, 9))
    t = np.asarray(t, dtype=float)
    for ax, (k, label) in zip(axes, keys):
        for name, run in runs.items():
            if k in run:
                ax.plot(t, np.degrees(np.asarray(run[k], dtype=float)), label=name, lw=0.9)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc='upper right')
    axes[0].set_title(title)
    axes[-1].set_xlabel('time (s)')
    return _save(fig, plt, path)


def plot_msi(path: str | Path, exposure_hours=(0.5, 1.0, 2.0, 4.0, 8.0)) -> Path:
    """Figures 13.6 (ISO curves) and 13.7 (O'Hanlon-McCauley MSI) in one PNG."""
    import matplotlib  # lazy: matplotlib only for the plot
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # lazy: matplotlib only for the plot

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.5))
    for t in exposure_hours:
        a, w = iso_msi_curves(t)
        a1.plot(w, a, label=f'{t:g} h')
    a1.set_xlabel('omega_e (rad/s)')
    a1.set_ylabel('a_z (m/s^2), 10 % MSI')
    a1.legend()
    a1.grid(True, alpha=0.3)
    w = np.linspace(0.1, 3.0, 300)
    for a in (0.5, 1.0, 2.0, 3.0):
        a2.plot(w, hm_msi(a, w), label=f'a_z = {a:g} m/s^2')
    a2.set_xlabel('omega_e (rad/s)')
    a2.set_ylabel('MSI (%), 2 h')
    a2.legend()
    a2.grid(True, alpha=0.3)
    return _save(fig, plt, path)
