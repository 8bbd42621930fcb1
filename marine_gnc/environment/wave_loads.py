"""Wave-induced roll moment from a wave spectrum (Fossen Section 8.1, used in Section 13.1.5).

Long-crested irregular waves are a sum of N harmonic components (the Longuet-Higgins model)

    zeta(x, y, t) = sum_i A_i cos(omega_i t - k_i (x cos chi + y sin chi) + eps_i),
    A_i = sqrt(2 S(omega_i) d_omega_i),  k_i = omega_i^2 / g  (deep water),

with seeded random phases eps_i and one random frequency per band (so the record does not
repeat). chi is the direction the waves travel *to* (NED, from North, clockwise); the
simulator's ``wave_direction_from`` is chi - pi.

The roll moment is the hydrostatic (Froude-Krylov) moment of the wave slope across the ship:
the restoring moment acts toward the local surface normal, so a surface slope s =
d zeta / d y_b rising to starboard gives

    K_wave = -rho g nabla GM_T * s_eff,    s = sum_i A_i k_i sin(beta) sin(theta_i),

with beta = chi - psi the wave direction relative to the bow (0 following, pi head sea) and
theta_i the component phase at the ship. s_eff reduces short waves by the slope averaged over
the beam B: sin(kappa) / kappa with kappa = k B |sin beta| / 2. For a ship moving with speed
U on a straight course the phase is omega_e t with the encounter frequency

    omega_e = omega - omega^2 U cos(beta) / g          (deep water, Fossen Section 8.2)

so the same loads drive the linear model (13.134) (:meth:`WaveRollMoment.linear`) and the
nonlinear craft (:meth:`WaveRollMoment.__call__`, a ``Disturbance``).
"""

from __future__ import annotations

import math

import numpy as np

from marine_gnc.core.validation import positive_numbers

G = 9.81


def modified_pm(omega, Hs: float, Tp: float) -> np.ndarray:
    """Modified Pierson-Moskowitz (ITTC) spectrum S(omega) (m^2 s/rad).

    S = A omega^-5 exp(-B omega^-4), A = 4 pi^3 Hs^2 / Tz^4, B = 16 pi^3 / Tz^4, with the
    zero-crossing period Tz = Tp / 1.408 (peak period Tp = T0). Its m0 is Hs^2 / 16.
    """
    positive_numbers(Hs=Hs, Tp=Tp)
    w = np.asarray(omega, dtype=float)
    Tz = Tp / 1.408
    A = 4.0 * math.pi ** 3 * Hs ** 2 / Tz ** 4
    B = 16.0 * math.pi ** 3 / Tz ** 4
    with np.errstate(divide='ignore', over='ignore', invalid='ignore'):
        S = A * w ** -5 * np.exp(-B * w ** -4)
    return np.where(w > 0, S, 0.0)


def jonswap(omega, Hs: float, Tp: float, gamma: float = 3.3) -> np.ndarray:
    """JONSWAP spectrum (ITTC form) S(omega) (m^2 s/rad).

    S = 155 Hs^2 / (T1^4 omega^5) exp(-944 / (T1^4 omega^4)) gamma^Y,
    Y = exp(-((0.191 omega T1 - 1) / (sqrt(2) sigma))^2), sigma = 0.07 for omega <= 5.24/T1
    else 0.09, with the mean period T1 = 0.834 Tp.
    """
    positive_numbers(Hs=Hs, Tp=Tp, gamma=gamma)
    w = np.asarray(omega, dtype=float)
    T1 = 0.834 * Tp
    sigma = np.where(w <= 5.24 / T1, 0.07, 0.09)
    with np.errstate(divide='ignore', over='ignore', invalid='ignore'):
        Y = np.exp(-((0.191 * w * T1 - 1.0) / (math.sqrt(2.0) * sigma)) ** 2)
        S = 155.0 * Hs ** 2 / (T1 ** 4 * w ** 5) * np.exp(-944.0 / (T1 ** 4 * w ** 4)) \
            * gamma ** Y
    return np.where(w > 0, S, 0.0)


SPECTRA = {'jonswap': jonswap, 'modified_pm': modified_pm}


def encounter_frequency(omega, U: float, beta: float) -> np.ndarray:
    """omega_e = omega - omega^2 U cos(beta) / g (signed; deep water)."""
    w = np.asarray(omega, dtype=float)
    return w - w * w * U * math.cos(beta) / G


def roll_restoring(rho: float, nabla: float, GM_T: float, g: float = G) -> float:
    """Hydrostatic roll stiffness rho g nabla GM_T (N m/rad)."""
    positive_numbers(rho=rho, nabla=nabla, GM_T=GM_T, g=g)
    return rho * g * nabla * GM_T


class WaveRollMoment:
    """Wave roll moment K_wave as a craft ``Disturbance`` (t, eta, nu) -> tau (6,).

    Parameters
    ----------
    Hs, Tp : significant wave height (m) and peak period (s).
    direction_to : chi, direction the waves travel to (rad, NED).
    restoring : rho g nabla GM_T (N m/rad) of the craft.
    spectrum : 'jonswap' or 'modified_pm'.
    seed : seed of phases and frequencies (numpy Generator).
    n : number of harmonic components.
    beam : ship beam (m) for the slope averaging (0: none).
    band : (omega_min, omega_max) in rad/s; default (0.2, 3.0) x peak frequency.
    gain : extra factor on the moment (a stand-in for the roll RAO's dynamic part).
    """

    def __init__(self, Hs: float, Tp: float, direction_to: float, restoring: float,
                 spectrum: str = 'jonswap', seed: int = 0, n: int = 120, beam: float = 0.0,
                 band: tuple[float, float] | None = None, gain: float = 1.0):
        if spectrum not in SPECTRA:
            raise ValueError(f'spectrum must be one of {sorted(SPECTRA)}, got {spectrum!r}')
        positive_numbers(Tp=Tp, restoring=restoring)
        if not (math.isfinite(Hs) and Hs >= 0.0):
            raise ValueError(f'Hs must be >= 0 and finite, got {Hs!r}')
        if not (isinstance(n, int) and n >= 1):
            raise ValueError(f'n must be a positive integer, got {n!r}')
        if not (math.isfinite(direction_to) and math.isfinite(beam) and beam >= 0.0
                and math.isfinite(gain)):
            raise ValueError('direction_to, beam (>= 0) and gain must be finite')
        w_p = 2.0 * math.pi / Tp
        lo, hi = band if band is not None else (0.2 * w_p, 3.0 * w_p)
        if not (0.0 < lo < hi and math.isfinite(hi)):
            raise ValueError(f'band must satisfy 0 < omega_min < omega_max, got {(lo, hi)}')
        rng = np.random.default_rng(seed)
        edges = np.linspace(lo, hi, n + 1)
        self.d_omega = np.diff(edges)
        # one random frequency inside each band: no repetition period of 2 pi / d_omega
        self.omega = edges[:-1] + rng.uniform(0.0, 1.0, n) * self.d_omega
        self.eps = rng.uniform(0.0, 2.0 * math.pi, n)
        S = SPECTRA[spectrum](self.omega, Hs, Tp)
        self.amplitude = np.sqrt(2.0 * S * self.d_omega)
        self.k = self.omega ** 2 / G
        self.Hs, self.Tp, self.chi = Hs, Tp, float(direction_to)
        self.restoring, self.beam, self.gain = float(restoring), float(beam), float(gain)

    def _slope_factor(self, beta: float) -> np.ndarray:
        """A_i k_i sin(beta) times the beam averaging factor per component."""
        sb = math.sin(beta)
        f = self.amplitude * self.k * sb
        if self.beam > 0.0:
            kappa = 0.5 * self.k * self.beam * abs(sb)
            f = f * np.sinc(kappa / math.pi)        # numpy sinc(x) = sin(pi x) / (pi x)
        return f

    def roll_moment(self, t: float, north: float, east: float, psi: float) -> float:
        """K_wave (N m) at time t for a ship at (north, east) with heading psi."""
        beta = self.chi - psi
        theta = self.omega * t - self.k * (north * math.cos(self.chi)
                                           + east * math.sin(self.chi)) + self.eps
        s = float(np.dot(self._slope_factor(beta), np.sin(theta)))
        return -self.gain * self.restoring * s

    def __call__(self, t: float, eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """Body load [X, Y, Z, K, M, N] (6,): the roll moment only."""
        tau = np.zeros(6)
        tau[3] = self.roll_moment(t, float(eta[0]), float(eta[1]), float(eta[5]))
        return tau

    def linear(self, t, U: float, psi: float = 0.0) -> np.ndarray:
        """K_wave (N m) at times t for a ship on the straight course psi at speed U.

        The ship starts at the origin, so theta_i = omega_e,i t + eps_i (encounter frequency)
        and the values equal :meth:`roll_moment` along that track.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        beta = self.chi - psi
        w_e = encounter_frequency(self.omega, U, beta)
        return -self.gain * self.restoring * (
            np.sin(np.outer(t, w_e) + self.eps) @ self._slope_factor(beta))

    def encounter_spectrum(self, U: float, psi: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(|omega_e| per component, roll-moment variance per component (N m)^2)."""
        beta = self.chi - psi
        var = 0.5 * (self.gain * self.restoring * self._slope_factor(beta)) ** 2
        return np.abs(encounter_frequency(self.omega, U, beta)), var
