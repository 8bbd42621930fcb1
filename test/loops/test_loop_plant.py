"""The plant loop without ROS: the simulator's decisions over the vessel and craft plants.

The loop, fed the commands the node gets, must step the plant exactly as the core plant
stepped by hand (bitwise), refuse (and count) the commands the node refuses, run the
``command_timeout`` watchdog, answer the lockstep question, and take parameter changes as the
node did (a change of only means keeps the random states).
"""

import math

import numpy as np
import pytest

from marine_gnc.core.config import ConfigError
from marine_gnc.sim.craft import CraftPlant
from marine_gnc.loops.base import OK, Refused, WARN
from marine_gnc.loops.plant import (
    ACTUATOR_COMMAND, CraftPlantLoop, is_craft_vessel, make_plant_loop, plant_specs,
    TAU_IDEAL, VesselPlantLoop)
from marine_gnc.models.craft import load_craft
from marine_gnc.models.linearize import trim
from marine_gnc.models.vessel import load_vessel
from marine_gnc.core.params import defaults
from marine_gnc.sim.vessel import EnvironmentSettings, Plant

VESSEL = load_vessel('supply_vessel')
NAMES = VESSEL.layout.names


def _vessel(**values) -> VesselPlantLoop:
    loop = make_plant_loop('supply_vessel', dict(values), VESSEL)
    assert isinstance(loop, VesselPlantLoop) and not loop.craft_mode
    return loop


def _reference_plant(values: dict) -> Plant:
    """The core plant set up as the simulator does it from its parameters."""
    v = defaults(plant_specs('supply_vessel'))
    v.update(values)
    env = EnvironmentSettings(**{k: v[k] for k in (
        'current_speed', 'current_direction_from', 'current_speed_std',
        'current_direction_std', 'current_time_constant', 'wind_speed',
        'wind_direction_from', 'wind_mean_std', 'wind_direction_std', 'wind_time_constant',
        'wind_gust_std', 'wind_gust_time_constant', 'wave_hs', 'wave_tp', 'wave_damping',
        'wave_direction_from', 'wave_drift_coefficient')},
        wave_response=tuple(v['wave_response']))
    p = Plant(VESSEL, env, v['step_size'], v['seed'], v['initial_state'])
    p.gnss.rate, p.gnss.noise_std = v['gnss_rate'], v['gnss_noise_std']
    p.gyro.noise_std = v['heading_noise_std']
    p.rate_gyro.noise_std = v['rate_noise_std']
    return p


def test_kinds_and_specs():
    assert is_craft_vessel('container_ship') and not is_craft_vessel('supply_vessel')
    assert isinstance(make_plant_loop('container_ship', {}), CraftPlantLoop)
    names = [s.name for s in plant_specs('supply_vessel')]
    assert names[:7] == ['step_size', 'control_period', 'real_time_factor', 'publish_clock',
                         'lockstep', 'paused', 'lockstep_timeout']
    assert 'wave_response' in names and 'external_load' not in names
    craft = [s.name for s in plant_specs('container_ship')]
    assert 'external_load' in craft and 'wave_spectrum' in craft and 'wind_speed' not in craft


def test_vessel_loop_steps_the_plant_bitwise_as_the_core_plant():
    values = {'seed': 3, 'initial_state': [1.0, -2.0, 0.3, 0.5, 0.0, 0.01]}
    loop = _vessel(**values)
    ref = _reference_plant(values)
    thrust = [2e4, -1e4, 5e4, 4e4]
    angle = [0.0, 0.0, 0.3, -0.2]
    for k in range(30):
        t = round(0.1 * k, 10)
        if k >= 1:
            loop.command(NAMES, angle, [], thrust, t)
            ref.thrust_cmd = np.array(thrust)
            ref.angle_cmd = np.array(angle)
        out = loop.step_period()
        ref.step()
        ref.step()
        m = ref.measure()
        assert out.t == ref.t == m.t
        assert np.array_equal(out.eta, ref.eta) and np.array_equal(out.nu, ref.nu)
        assert (out.meas.gnss is None) == (m.gnss is None)
        if m.gnss is not None:
            assert np.array_equal(out.meas.gnss, m.gnss)
        assert out.meas.heading == m.heading
        assert np.array_equal(out.meas.rates, m.rates)
        assert np.array_equal(out.meas.accel, m.accel)
        assert np.array_equal(out.wind, m.wind_apparent)
        assert np.array_equal(out.eta_w, m.eta_w)
    assert out.gnss_var == 0.3 ** 2 and out.attitude_var == 1e-4
    assert out.heading_var == math.radians(0.1) ** 2 and out.rate_var == 0.0005 ** 2
    assert out.gnss_altitude == -float(VESSEL.gnss_antenna[2])
    assert loop.status().level == OK and loop.status().values['mode'] == 'actuators'


def test_vessel_commands_refused_and_counted():
    loop = _vessel()
    before = loop.plant.thrust_cmd.copy()
    bad = [([], [], [], [], 1.0, 'no joint names'),
           (['bow_tunnel_1'], [], [], [], 1.0, 'effort (thrust) or velocity'),
           (['bow_tunnel_1'], [0.1, 0.2], [], [1.0], 1.0, 'position must be empty'),
           (['bow_tunnel_1'], [], [], [math.nan], 1.0, 'NaN or Inf in the command'),
           (['no_such'], [], [], [1.0], 1.0, 'unknown actuator "no_such"')]
    for names, pos, vel, eff, t, reason in bad:
        with pytest.raises(Refused) as exc:
            loop.command(names, pos, vel, eff, t)
        assert exc.value.topic == ACTUATOR_COMMAND and exc.value.reason.startswith(reason)
    loop.command(['bow_tunnel_1'], [], [], [1e4], 2.0)
    with pytest.raises(Refused, match='out-of-order'):
        loop.command(['bow_tunnel_1'], [], [], [2e4], 1.5)
    assert loop.refused[ACTUATOR_COMMAND] == len(bad) + 1
    # an unknown name after the stamp check does not record the stamp
    with pytest.raises(Refused):
        loop.command(['nope'], [], [], [1.0], 3.0)
    loop.command(['bow_tunnel_1'], [], [], [1.5e4], 2.0)        # equal stamp: accepted
    expect = before.copy()
    expect[0] = 1.5e4
    assert np.array_equal(loop.plant.thrust_cmd, expect)
    # shaft speed in velocity: thrust from the thruster's speed map; angles kept
    i = VESSEL.layout.index('azimuth_port')
    th = VESSEL.layout.thrusters[i]
    loop.command(['azimuth_port'], [0.4], [10.0], [], 2.5)
    assert loop.plant.thrust_cmd[i] == th.thrust_from_speed(10.0) > 0.0
    assert loop.plant.angle_cmd[i] == 0.4 and loop.plant.thrust_cmd[0] == 1.5e4


def test_lockstep_command_due():
    loop = _vessel()
    out = loop.step_period()
    assert out.t == pytest.approx(0.1)
    assert loop.command_due(out.t)
    loop.command(NAMES, [], [], [0.0] * 4, out.t - 5e-7)      # within the tolerance
    assert not loop.command_due(out.t)
    out = loop.step_period()
    loop.command(NAMES, [], [], [0.0] * 4, out.t - 2e-6)
    assert loop.command_due(out.t)
    loop.missed()
    assert loop.status().values['lockstep_misses'] == 1


def test_watchdog_and_ideal_force():
    loop = _vessel(command_timeout=0.3)
    loop.command(NAMES, [], [], [1e4] * 4, 0.05)
    warnings = [loop.step().warning for _ in range(10)]
    # plant time 0 at the command: the watchdog acts before the step at t = 0.35
    assert warnings[:7] == [''] * 7 and warnings[7] == 'no actuator command: thrust set to zero'
    assert warnings[8:] == ['', '']
    assert not loop.plant.thrust_cmd.any()
    st = loop.status()
    assert st.level == WARN and st.message == 'no actuator command: thrust set to zero'
    assert st.values['command_age'] == f'{loop.t:.2f}'
    loop.tau_ideal(np.array([1e5, 0.0, 0.0]), 0.6)
    assert loop.mode == 'tau_ideal' and loop.status().level == OK
    assert np.array_equal(loop.plant.tau_actuators, [1e5, 0.0, 0.0])
    with pytest.raises(Refused):
        loop.tau_ideal(np.zeros(3), 0.5)
    with pytest.raises(Refused, match='non-finite'):
        loop.tau_ideal(np.array([math.inf, 0.0, 0.0]), 0.7)
    assert loop.refused[TAU_IDEAL] == 2
    for _ in range(8):
        loop.step()
    assert np.array_equal(loop.plant.tau_ideal, np.zeros(3))    # zero, still ideal


def test_parameter_changes_keep_or_rebuild_the_environment():
    loop = _vessel()
    cur, wind, waves = loop.plant.current, loop.plant.wind, loop.plant.waves
    for _ in range(5):
        loop.step_period()
    v = dict(loop.values, current_speed=0.9, wave_hs=1.0)
    assert loop.validate(v) is None
    loop.apply(v, ['current_speed', 'wave_hs'])
    assert loop.plant.current is cur and cur.speed == 0.9 and loop.plant.waves is waves
    assert loop.plant.env.wave_hs == 1.0
    loop.apply(dict(v, wind_gust_std=0.5), ['wind_gust_std'])
    assert loop.plant.wind is not wind and loop.plant.wind.speed == 10.0
    # sensors and failures
    # (an empty window, end == start, is dropped; one with its end before its start is
    # refused: test_hostile_input)
    v = dict(loop.values, gnss_dropout_windows=[5.0, 10.0, 3.0, 3.0], gnss_noise_std=1.0,
             failed_actuators=['azimuth_port'])
    loop.apply(v, ['gnss_dropout_windows', 'gnss_noise_std', 'failed_actuators'])
    assert loop.plant.gnss.dropout_windows == [(5.0, 10.0)]
    assert loop.plant.gnss.noise_std == 1.0
    t, states = loop.health()
    assert t == loop.t and [f for _, f in states] == [n == 'azimuth_port' for n in NAMES]
    assert loop.validate(dict(v, failed_actuators=['bogus'])) == \
        "failed_actuators: unknown actuators ['bogus']"
    with pytest.raises(ConfigError):
        _vessel(failed_actuators=['bogus'])


def test_vessel_reset():
    loop = _vessel(initial_state=[1.0, 2.0, 0.1, 0.0, 0.0, 0.0])
    with pytest.raises(Refused, match='zero stamp'):
        loop.command(NAMES, [], [], [5e4] * 4, 0.0)
    loop.command(NAMES, [], [], [5e4] * 4, 0.05)
    for _ in range(20):
        loop.step_period()
    assert loop.reset() == 'plant reset to initial_state'
    assert loop.plant.x.tolist() == [1.0, 2.0, 0.1, 0.0, 0.0, 0.0]
    assert not loop.plant.thrusters.thrust.any()


DELTA = math.radians(10.0)


def test_craft_loop_steps_bitwise_as_the_core_plant():
    ship = load_craft('container_ship')
    x0, u0 = trim(ship, 7.3)
    loop = make_plant_loop('container_ship', {'initial_speed': 7.3, 'seed': 1}, ship)
    assert isinstance(loop, CraftPlantLoop) and loop.craft_mode
    assert np.array_equal(loop.plant.x, x0)
    ref = CraftPlant(ship, x0, dt=0.05, u0=u0)
    ref.gnss.rate, ref.gnss.noise_std = 2.0, 0.3
    for k in range(40):
        t = round(0.1 * k, 10)
        if k >= 1:
            loop.command(['rudder', 'propeller'], [DELTA, 0.0], [0.0, float(u0[1])], [], t)
            ref.command([DELTA, u0[1]])
        out = loop.step_period()
        ref.step()
        ref.step()
        m = ref.measure()
        assert out.t == m.t
        assert np.array_equal(out.eta, ref.eta) and np.array_equal(out.nu, ref.nu)
        assert out.meas.heading == m.heading
        assert np.array_equal(out.meas.roll_pitch, m.roll_pitch)
        assert out.roll_pitch == (float(m.roll_pitch[0]), float(m.roll_pitch[1]))
        assert np.array_equal(out.meas.accel, m.accel)
        assert np.array_equal(out.u_actual, ref.u_actual)
    assert out.actuators == [('rudder', 'position'), ('propeller', 'velocity')]
    assert out.attitude_var == math.radians(0.05) ** 2
    assert out.eta_w is None and out.wind is None


def test_craft_commands_by_field_timeout_and_reset():
    loop = make_plant_loop('container_ship', {'wave_hs': 2.0, 'initial_heading': 0.5})
    plant = loop.plant
    assert len(plant.disturbances) == 2          # constant load + wave roll moment
    n0 = plant.cmd[1]
    loop.command(['rudder'], [0.1], [], [], 1.0)
    assert plant.cmd[0] == 0.1 and plant.cmd[1] == n0
    bad = [(['rudder'], [math.nan], [], [], 1.2, 'NaN or Inf for actuator "rudder"'),
           (['no_such_rudder'], [0.1], [], [], 1.2, 'unknown actuator'),
           (['propeller'], [1.0], [], [], 1.2, 'velocity must have one entry per name'),
           (['rudder'], [0.3], [], [], 0.5, 'out-of-order'),
           ([], [], [], [], 1.2, 'no joint names')]
    for names, pos, vel, eff, t, reason in bad:
        with pytest.raises(Refused) as exc:
            loop.command(names, pos, vel, eff, t)
        assert exc.value.reason.startswith(reason)
    assert loop.refused[ACTUATOR_COMMAND] == len(bad)
    assert plant.cmd[0] == 0.1
    loop.command(['rudder', 'propeller'], [0.2, 0.0], [0.0, 5.0], [], 1.1)
    assert list(plant.cmd) == [0.2, 5.0]
    assert loop.timeout() == 'no actuator command: rudder amidships'
    assert list(plant.cmd) == [0.0, 5.0]
    # the watchdog from the step: rudder amidships after command_timeout
    loop.command(['rudder'], [0.2], [], [], 1.2)
    t_cmd = loop.t
    texts, times = [], []
    for _ in range(45):
        times.append(loop.t)
        texts.append(loop.step().warning)
    k = next(i for i, t in enumerate(times) if t - t_cmd > 2.0)   # the first step after 2 s
    assert 2.0 < times[k] - t_cmd < 2.0 + 0.05 + 1e-9
    assert texts == [''] * k + ['no actuator command: rudder amidships'] + [''] * (44 - k)
    assert plant.cmd[0] == 0.0
    assert loop.status().message == 'no actuator command: rudder amidships'
    # external load live; reset back to the initial state
    v = dict(loop.values, external_load=[0.0, 0.0, 0.0, 0.0, 0.0, 1e6])
    loop.apply(v, ['external_load'])
    assert loop.load.tau[5] == 1e6
    assert loop.reset() == 'craft reset to its initial state'
    x0, _ = loop._x0()
    assert np.array_equal(plant.x, x0) and np.array_equal(plant.cmd, plant.servo.u)
    with pytest.raises(Refused):
        loop.tau_ideal(np.zeros(3), 2.0)
