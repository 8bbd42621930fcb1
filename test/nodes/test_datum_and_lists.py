"""Issue 15 smaller items: the datum in degrees, and empty lists from the command line.

- ``datum_lat_deg``/``datum_lon_deg`` (degrees, NavSatFix's unit) are the datum of
  ``map_ned``; the radian ``datum_lat``/``datum_lon`` stay as deprecated copies that follow
  (at start-up and live, either way). A simulator given the datum in degrees publishes fixes
  that a Kalman observer given the same datum in (deprecated) radians puts at the same map
  position, and the default datum is the old radian value bit for bit.
- A list parameter with a placeholder default (``failed_actuators: ['']``) takes an empty
  list from ``-p failed_actuators:=[]`` at start-up and from ``ros2 param set /simulator
  failed_actuators "[]"``, which sends an empty *bool* array; a list of the wrong type is
  still refused.
"""

from __future__ import annotations

import math

import pytest
import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rclpy.context import Context
from rclpy.parameter import Parameter

from marine_gnc.core.frames import fix_to_ned, ned_to_fix
from marine_gnc.loops.datum import DATUM_SPECS, datum_followers, resolve_datum
from marine_gnc.nodes import common as c


def test_datum_rules_without_ros():
    d = resolve_datum({})
    # the default is the old radian parameter, bit for bit
    assert d['datum_lat'] == c.DEFAULT_DATUM_LAT and d['datum_lon'] == c.DEFAULT_DATUM_LON
    assert (d['datum_lat_deg'], d['datum_lon_deg']) == (63.44, 10.40)
    d = resolve_datum({'datum_lat_deg': 58.97, 'datum_lon_deg': 5.73})
    assert d['datum_lat'] == math.radians(58.97) and d['datum_lon'] == math.radians(5.73)
    d = resolve_datum({'datum_lat': math.radians(58.97)})       # deprecated, alone
    assert d['datum_lat_deg'] == pytest.approx(58.97, abs=1e-12)
    with pytest.raises(ValueError, match='disagree'):
        resolve_datum({'datum_lat_deg': 59.0, 'datum_lat': math.radians(58.0)})
    assert datum_followers({'datum_lon_deg': 5.0}) == {'datum_lon_deg': 5.0,
                                                       'datum_lon': math.radians(5.0)}
    assert [s.name for s in DATUM_SPECS][:2] == ['datum_lat_deg', 'datum_lon_deg']


def _node(cls_name: str, module: str, domain_id: int, overrides: list, args=None):
    import importlib
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id, args=args)
    cls = getattr(importlib.import_module(f'marine_gnc.nodes.{module}'), cls_name)
    return ctx, cls(context=ctx, parameter_overrides=overrides)


def test_datum_in_degrees_on_the_simulator_and_radians_on_the_observer(domain_id):
    lat, lon = 58.9700, 5.7300                      # Stavanger
    ctx, sim = _node('Simulator', 'simulator', domain_id, [
        Parameter('datum_lat_deg', value=lat), Parameter('datum_lon_deg', value=lon)])
    ctx2, obs = _node('KalmanObserver', 'kalman_observer', domain_id, [
        Parameter('datum_lat', value=math.radians(lat)),
        Parameter('datum_lon', value=math.radians(lon))])
    try:
        for n in (sim, obs):
            assert n.p('datum_lat_deg') == pytest.approx(lat, abs=1e-12)
            assert n.p('datum_lon_deg') == pytest.approx(lon, abs=1e-12)
            assert n.p('datum_lat') == pytest.approx(math.radians(lat), abs=1e-15)
        # a fix made about the simulator's datum lands where it was in the observer's map
        fix_lat, fix_lon, _ = ned_to_fix(120.0, -35.0, 0.0, sim.p('datum_lat'),
                                         sim.p('datum_lon'))
        assert fix_lat == pytest.approx(lat, abs=0.01)       # degrees, as NavSatFix
        back = fix_to_ned(fix_lat, fix_lon, 0.0, obs.p('datum_lat'), obs.p('datum_lon'))
        assert back[0] == pytest.approx(120.0, abs=1e-6)
        assert back[1] == pytest.approx(-35.0, abs=1e-6)
        # live, either unit: the other follows
        assert sim.set_parameters([Parameter('datum_lat_deg', value=60.0)])[0].successful
        assert sim.p('datum_lat') == math.radians(60.0)
        assert obs.set_parameters([Parameter('datum_lon', value=math.radians(6.0))])[0] \
            .successful
        assert obs.p('datum_lon_deg') == pytest.approx(6.0, abs=1e-12)
    finally:
        for n, x in ((sim, ctx), (obs, ctx2)):
            n.destroy_node()
            rclpy.shutdown(context=x)


def test_disagreeing_datum_units_are_refused(domain_id):
    from marine_gnc.core.config import ConfigError
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    from marine_gnc.nodes.simulator import Simulator
    try:
        with pytest.raises(ConfigError, match='disagree'):
            Simulator(context=ctx, parameter_overrides=[
                Parameter('datum_lat_deg', value=59.0),
                Parameter('datum_lat', value=math.radians(58.0))])
    finally:
        rclpy.shutdown(context=ctx)


def test_empty_failed_actuators_from_the_command_line(domain_id):
    # at start-up: ``-p failed_actuators:=[]`` (rcl gives it no type)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id,
               args=['simulator', '--ros-args', '-p', 'failed_actuators:=[]'])
    from marine_gnc.nodes.simulator import Simulator
    sim = Simulator(context=ctx)
    try:
        prm = sim.get_parameter('failed_actuators')
        assert prm.type_ == Parameter.Type.STRING_ARRAY and list(prm.value) == []
        assert not any(sim.plant.thrusters.failed)
        name = sim.layout.names[0]
        assert sim.set_parameters([Parameter('failed_actuators', value=[name])])[0].successful
        assert sim.plant.thrusters.failed[0]
        # what ``ros2 param set /simulator failed_actuators "[]"`` sends: an empty bool array
        empty = Parameter.from_parameter_msg(ParameterMsg(
            name='failed_actuators',
            value=ParameterValue(type=ParameterType.PARAMETER_BOOL_ARRAY)))
        res = sim.set_parameters([empty])[0]
        assert res.successful, res.reason
        prm = sim.get_parameter('failed_actuators')
        assert prm.type_ == Parameter.Type.STRING_ARRAY and list(prm.value) == []
        assert not any(sim.plant.thrusters.failed)
        # a non-empty list of another type, and a number, are still refused
        for bad in (Parameter('failed_actuators', value=[1, 2]),
                    Parameter('failed_actuators', value=3)):
            assert not sim.set_parameters([bad])[0].successful
        assert list(sim.get_parameter('failed_actuators').value) == []
    finally:
        sim.destroy_node()
        rclpy.shutdown(context=ctx)
