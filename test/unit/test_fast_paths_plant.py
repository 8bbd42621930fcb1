"""The plant side's hand-optimised paths of issue 29 against the general code they shortcut.

The level heading round trip (``frames.heading_wire`` at roll and pitch +0.0), the list path
of ``frames.finite``, the actuator index table and the clock-less stamp check must give what
the general code gives, to the bit: the batch runner equals the ROS run only if they do.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from marine_gnc.core import frames
from marine_gnc.models.thrusters import Thruster, ThrusterLayout


def _bits(x: float) -> bytes:
    return struct.pack('<d', x)


def test_level_heading_wire_is_the_general_round_trip_to_the_bit():
    rng = np.random.default_rng(29)
    edges = [0.0, -0.0, math.pi, -math.pi, 2 * math.pi, -2 * math.pi, 5e-324, -5e-324,
             1e-300, math.nextafter(math.pi, 0.0), 3 * math.pi, 1e10, -1e10]
    values = edges + rng.uniform(-4.0, 4.0, 20000).tolist() + \
        rng.uniform(-1e-6, 1e-6, 5000).tolist() + rng.uniform(-100.0, 100.0, 5000).tolist()
    differ = [psi for psi in values
              if _bits(frames.heading_wire(psi)) != _bits(frames.attitude_wire(0.0, 0.0, psi)[2])]
    assert differ == []
    # -0.0 roll takes the general path (its sine is -0.0): still the general result
    assert _bits(frames.heading_wire(-0.0, -0.0, 0.0)) == \
        _bits(frames.attitude_wire(-0.0, 0.0, -0.0)[2])


@pytest.mark.parametrize('psi', [math.nan, math.inf])
def test_level_heading_wire_refuses_what_the_general_path_refuses(psi):
    with pytest.raises(ValueError):
        frames.attitude_wire(0.0, 0.0, psi)
    with pytest.raises(ValueError):
        frames.heading_wire(psi)


def test_finite_of_a_list_agrees_with_the_array_check():
    cases = [[1.0, 2.0], [1.0, math.nan], [math.inf], [], [1, 2], [True], [[1.0, 2.0]],
             [[1.0, math.nan]], ['a'], [np.float64(3.0)], [None]]
    for v in cases:
        try:
            want = bool(np.isfinite(np.asarray(v, dtype=float)).all())
        except (TypeError, ValueError):
            want = False
        assert bool(frames.finite(v)) is want, v


def test_actuator_index_is_the_first_of_its_name():
    def t(name):
        return Thruster(name=name, kind='tunnel', x=1.0, y=0.0, max_thrust=1e4,
                        max_shaft_speed=20.0, time_constant=1.0, rate_limit=1e4)
    lay = ThrusterLayout([t('a'), t('b'), t('a')])
    assert [lay.index(n) for n in ('a', 'b')] == [0, 1]
    with pytest.raises(KeyError):
        lay.index('c')


def test_try_admit_without_a_clock_is_check_then_accept():
    """The clock-less quick path of StampGuard.try_admit against check() and accept()
    (random stamps: repeats, equal, zero, negative, NaN, out of order; both allow_equal)."""
    from marine_gnc.loops.base import StampGuard
    rng = np.random.default_rng(7)
    fast, slow = StampGuard(), StampGuard()
    pool = [0.0, -1.0, math.nan, 1.0, 2.0, 2.0, 3.5]
    for _ in range(20000):
        topic = str(rng.integers(3))
        t = float(rng.choice(pool)) if rng.random() < 0.2 else float(rng.uniform(0.0, 10.0))
        eq = bool(rng.integers(2))
        want = slow.check(topic, t, eq)
        if want is None:
            slow.accept(topic, t)
        assert fast.try_admit(topic, t, eq) == want
        assert fast.last == slow.last and fast.ref == slow.ref


class _BatchOnly:
    """A generator for the plant's own batched calls (of ``size`` draws): NaN, drawing
    nothing, so that the models below draw from the generator themselves; any other call
    (the GNSS noise) is the generator's."""

    def __init__(self, rng: np.random.Generator, size: int):
        self.rng, self.size = rng, size

    def standard_normal(self, size=None):
        if size == self.size:
            return np.full(size, math.nan)
        return self.rng.standard_normal(size)


def _drawing_their_own(p) -> None:
    """Plant ``p``'s environment models and sensors drawing their own numbers from its
    generators as they did before Plant.step drew for them: one scalar call per
    Gauss-Markov process, (6,) for the waves, one call each for the gyros."""
    from marine_gnc.environment.waves import WaveMotion
    from marine_gnc.sim.sensors import Gyrocompass
    env, sen = p.rng_env, p.rng_sensor
    cur, wind, waves, gyro, rg = p.current, p.wind, p.waves, p.gyro, p.rate_gyro
    cur.advance = lambda dt, z: [g.step(dt, env) for g in (cur._dv, cur._dbeta)]
    wind_gm = (wind._dmean, wind._ddir, wind._gust)
    wind.advance = lambda dt, z: [g.step(dt, env) for g in wind_gm]
    waves.advance = lambda z: WaveMotion.advance(waves, env.standard_normal(6).tolist())
    gyro.reading = lambda psi, n, t=None: Gyrocompass.reading(gyro, psi, sen.standard_normal(),
                                                              t)
    rg.reading = lambda p_, q, r, n: np.asarray([p_, q, r]) + rg.noise_std * \
        sen.standard_normal(3)
    p.rng_env, p.rng_sensor = _BatchOnly(env, 11), _BatchOnly(sen, 4)


def test_plant_draws_for_its_models_as_they_drew_themselves():
    """Plant.step's one call for the environment's draws and measure's one call for the
    gyrocompass and the rate gyro give, to the bit, the trajectory and the measurements of
    each model drawing its own numbers in the order of the models (current, wind, waves;
    gyrocompass, rate gyro), and leave the generators where those left them."""
    from marine_gnc.models.vessel import load_vessel
    from marine_gnc.sim.vessel import Plant
    vessel = load_vessel('supply_vessel')
    batched, own = Plant(vessel, seed=11), Plant(vessel, seed=11)
    _drawing_their_own(own)
    for p in (batched, own):
        p.thrust_cmd[:] = 0.4 * np.array([t.max_thrust for t in vessel.layout.thrusters])
    for k in range(600):
        batched.step()
        own.step()
        if k % 2:
            a, b = batched.measure(), own.measure()
            assert _bits(a.heading) == _bits(b.heading)
            assert a.rates.tobytes() == b.rates.tobytes()
            assert (a.gnss is None) == (b.gnss is None)
            if a.gnss is not None:
                assert a.gnss.tobytes() == b.gnss.tobytes()
    assert batched.x.tobytes() == own.x.tobytes()
    assert batched.waves.x.tobytes() == own.waves.x.tobytes()
    assert batched.wind.velocity() == own.wind.velocity()
    assert batched.current.velocity() == own.current.velocity()
    assert batched.rng_env.standard_normal() == own.rng_env.rng.standard_normal()
    assert batched.rng_sensor.standard_normal() == own.rng_sensor.rng.standard_normal()


def test_environment_advance_is_step_with_the_draws_given():
    """Current, Wind and WaveMotion: advance with the draws of one call is step (and the
    waves' matrix oracle) with the generator, to the bit."""
    from marine_gnc.environment.current import Current
    from marine_gnc.environment.waves import WaveMotion
    from marine_gnc.environment.wind import Wind
    pairs = [(Current(), Current()), (Wind(), Wind())]
    ga, gb = np.random.default_rng(3), np.random.default_rng(3)
    for _ in range(3000):
        for a, b in pairs:
            a.step(0.1, ga)
            b.advance(0.1, gb.standard_normal(b.DRAWS).tolist())
            assert a.velocity() == b.velocity()
    # the draws' order against the matrix oracle's (3, 2) draw: n_0, n_1 of each DOF
    wa, wb = WaveMotion(), WaveMotion()
    for _ in range(3000):
        wa.step_reference(ga)
        wb.advance(gb.standard_normal(wb.DRAWS).tolist())
    assert np.allclose(wa.x, wb.x, rtol=1e-9, atol=1e-12 * wa.sigma.max())


def test_rate_gyro_reading_is_the_array_form():
    from marine_gnc.sim.sensors import RateGyro
    g = RateGyro(noise_std=0.003)
    rng = np.random.default_rng(5)
    for _ in range(2000):
        rates, n = rng.normal(0.0, 0.1, 3), rng.standard_normal(3)
        want = rates + g.noise_std * n
        assert g.reading(*rates.tolist(), n.tolist()).tobytes() == want.tobytes()
