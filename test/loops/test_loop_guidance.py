"""GuidanceLoop without rclpy: route handling, steps, switching, watchdog, parameters, status."""

import math

import numpy as np
import pytest

from marine_gnc.guidance.los import LosGuidance
from marine_gnc.loops.base import ERROR, OK, WARN, Refused
from marine_gnc.loops.guidance import (GUIDANCE_KEYS, PARAMS, STATE_ODOM, WAYPOINTS,
                                       GuidanceLoop, flat_route, waypoints_param)
from marine_gnc.core.params import check_values, defaults

NU = np.zeros(3)


def make(**over) -> GuidanceLoop:
    v = defaults(PARAMS)
    v['waypoints'] = None
    v.update(over)
    return GuidanceLoop(v)


def test_params_are_the_nodes():
    names = [s.name for s in PARAMS]
    assert names == ['method', 'lookahead', 'enclosure_radius', 'acceptance_radius',
                     'switching', 'along_track_margin', 'ilos_sigma', 'speed',
                     'approach_first', 'state_timeout', 'watchdog_period']
    d = defaults(PARAMS)
    assert (d['lookahead'], d['acceptance_radius'], d['speed'], d['state_timeout']) == \
        (525.0, 350.0, 7.0, 2.0)
    assert check_values(PARAMS, {'acceptance_radius': 0.0}) == \
        'acceptance_radius: must be > 0, got 0.0'
    assert check_values(PARAMS, {'method': 'pure_pursuit'}).startswith('method: must be one')
    assert flat_route([1.0, 2.0, 3.0]) == 'needs pairs [N1, E1, N2, E2, ...], got 3 values'
    assert flat_route('abc') is not None and flat_route(None) is None
    assert waypoints_param([]) is None
    assert waypoints_param([1, 2, 3, 4]).tolist() == [[1.0, 2.0], [3.0, 4.0]]


def test_no_route_nothing_published_then_route_heading_speed_and_errors():
    g = make(lookahead=20.0, acceptance_radius=5.0, speed=2.0)
    assert g.status(0.0).level == WARN and g.status(0.0).message == 'waiting for state/odom'
    assert g.on_state(np.array([10.0, 5.0, 0.3]), NU, 10.0, 100.0) is None
    st = g.status(100.1)
    assert (st.level, st.message) == (WARN, 'no route: nothing published')
    out = g.on_route(np.array([[0.0, 0.0], [100.0, 0.0]]), 100.1)
    # a state is known: the new heading comes at once
    assert out.heading == pytest.approx(-math.atan(5.0 / 20.0), abs=1e-15)
    assert (out.speed, out.cross_track, out.along_track, out.active_leg) == \
        (2.0, 5.0, 90.0, 1)
    st = g.status(100.2)
    assert (st.level, st.message) == (OK, 'following (lookahead)')
    assert st.values['cross_track_error'] == '5.000' and st.values['legs'] == 1
    # replaced by an East-going route: 10 m to port of it
    out = g.on_route(np.array([[0.0, 0.0], [0.0, 100.0]]), 100.2)
    assert out.heading == pytest.approx(math.pi / 2 + math.atan(10.0 / 20.0), abs=1e-15)
    assert out.cross_track == -10.0
    # speed 0: the speed is not published
    g.apply({'speed': 0.0})
    assert g.on_state(np.array([10.0, 5.0, 0.3]), NU, 10.1, 100.3).speed is None


def test_refusals_are_counted_and_the_route_kept():
    g = make(lookahead=20.0, acceptance_radius=5.0)
    with pytest.raises(Refused, match='empty route; no route: nothing published'):
        g.on_route(np.zeros((0, 2)), 0.0)
    g.on_route(np.array([[0.0, 0.0], [100.0, 0.0]]), 0.0)
    with pytest.raises(Refused, match='non-finite coordinates.*keeping the current route'):
        g.on_route(np.array([[0.0, 0.0], [math.nan, 1.0]]), 0.0)
    exc = g.refuse_route('route must be in a world frame (map_ned), got "base_link_frd"')
    assert exc.topic == WAYPOINTS and g.refused[WAYPOINTS] == 3
    assert g.status(0.0).values['last_error'].startswith('route refused: route must be')
    assert g.guidance.route.points.tolist() == [[0.0, 0.0], [100.0, 0.0]]
    g.on_state(np.array([10.0, 5.0, 0.0]), NU, 10.0, 0.0)
    with pytest.raises(Refused, match='out-of-order stamp 9.000 s'):
        g.on_state(np.array([10.0, 5.0, 0.0]), NU, 9.0, 0.1)
    with pytest.raises(Refused, match='zero stamp'):
        g.on_state(np.array([10.0, 5.0, 0.0]), NU, 0.0, 0.1)
    assert g.refused[STATE_ODOM] == 2


def test_approach_first_waits_for_the_first_state_duplicates_dropped_and_finish():
    logs = []
    g = make(approach_first=True, lookahead=10.0, acceptance_radius=2.0)
    g.log = lambda level, text: logs.append((level, text))
    assert g.on_route(np.array([[0.0, 50.0]]), 0.0) is None
    assert g.guidance.route is None and g.pending is not None
    assert logs[-1] == ('info', 'route from guidance/waypoints (1 waypoints) waits for the '
                        'first state (approach_first)')
    out = g.on_state(np.array([0.0, 0.0, 0.0]), NU, 1.0, 1.0)
    assert out.heading == math.pi / 2 and g.guidance.route.n_legs == 1
    out = g.on_state(np.array([0.0, 49.0, 0.0]), NU, 1.1, 1.1)
    assert g.guidance.finished and out.active_leg == -1 and out.heading == math.pi / 2
    assert logs[-1] == ('info', 'last waypoint reached: holding the course of the last leg')
    assert g.status(1.2).message == 'route finished: holding the course of the last leg'
    out = g.on_route(np.array([[100.0, 49.0], [100.0, 49.0]]), 1.2)
    assert ('warning', 'route from guidance/waypoints: waypoint 1 repeats the previous one: '
            'dropped') in logs
    assert not g.guidance.finished and g.guidance.route.n_legs == 1
    assert out.heading == 0.0


def test_steps_equal_a_bare_los_guidance_with_the_nodes_dt():
    """The loop's steps are LosGuidance.update with dt = min(t - t_prev, state_timeout)."""
    route = np.array([[0.0, 0.0], [200.0, 0.0], [200.0, 200.0], [0.0, 300.0]])
    g = make(method='ilos', lookahead=40.0, acceptance_radius=10.0, ilos_sigma=0.5,
             state_timeout=0.3)
    ref = LosGuidance(method='ilos', lookahead=40.0, radius=525.0, acceptance_radius=10.0,
                      switching='both', along_track_margin=0.0, sigma=0.5)
    g.on_route(route, 0.0)
    ref.set_route(route)
    rng = np.random.default_rng(4)
    p, t, t_prev, n_switch = np.array([0.0, 5.0]), 10.0, None, 0
    for k in range(900):
        t += 0.1 if k % 100 else 1.0            # gaps longer than state_timeout
        p = p + np.array([1.0, 0.2]) * (1 if k < 200 else 0) + rng.normal(0.0, 0.3, 2)
        if k >= 200:
            p = p + np.array([0.0, 1.0]) if k < 400 else p + np.array([-1.0, 0.5])
        out = g.on_state(np.array([p[0], p[1], 0.0]), NU, t, t)
        dt = 0.0 if t_prev is None else min(t - t_prev, 0.3)
        t_prev = t
        want = ref.update(p, dt)
        assert out.los == want
        assert out.heading == float(want.chi_d) and out.cross_track == want.cross_track
        n_switch += want.switched
    assert n_switch >= 2 and g.guidance.e_int == ref.e_int


def test_watchdog_holds_the_last_heading_and_speed_with_error_until_state_returns():
    logs = []
    g = make(lookahead=20.0, acceptance_radius=5.0, speed=3.0, state_timeout=0.5)
    g.log = lambda level, text: logs.append((level, text))
    assert g.on_watchdog(0.0) is None                   # no state yet: nothing
    g.on_route(np.array([[0.0, 0.0], [100.0, 0.0]]), 0.0)
    want = g.on_state(np.array([10.0, 5.0, 0.0]), NU, 10.0, 50.0).heading
    assert g.on_watchdog(50.4) is None
    out = g.on_watchdog(50.6)
    assert (out.heading, out.speed, out.cross_track, out.active_leg) == (want, 3.0, None, None)
    assert logs[-1] == ('error', 'state/odom lost (0.6 s): holding the last heading')
    assert g.on_watchdog(51.1).heading == want          # re-published every tick
    assert [lv for lv, _ in logs].count('error') == 1   # logged once
    st = g.status(51.2)
    assert (st.level, st.message) == (ERROR, 'state/odom lost (1.2 s): holding the last '
                                             'heading')
    assert st.values['state_age'] == '1.20'
    g.on_state(np.array([10.0, 5.0, 0.0]), NU, 10.1, 51.3)
    assert logs[-1] == ('info', 'fresh state again: guidance resumed')
    assert g.status(51.4).level == OK


def test_live_parameters_validate_and_apply():
    g = make(lookahead=20.0, acceptance_radius=5.0)
    g.on_route(np.array([[0.0, 0.0], [100.0, 0.0]]), 0.0)
    g.on_state(np.array([10.0, 5.0, 0.0]), NU, 10.0, 0.0)
    assert g.validate({'lookahead': 0.0}) == \
        'guidance refused: lookahead must be > 0 and finite, got 0.0'
    assert g.validate({'waypoints': [0.0, 0.0]}) == 'route refused: route needs at least ' \
        'two distinct points (only one left; add a second waypoint)'
    assert g.validate({'method': 'enclosure', 'enclosure_radius': 30.0}) is None
    g.apply({'method': 'enclosure', 'enclosure_radius': 30.0})
    assert g.guidance.route is not None                 # re-configured, route kept
    out = g.on_state(np.array([10.0, 5.0, 0.0]), NU, 10.1, 0.1)
    assert out.heading == pytest.approx(-math.atan(5.0 / math.sqrt(30.0 ** 2 - 5.0 ** 2)),
                                        abs=1e-15)
    assert out.los.delta == math.sqrt(30.0 ** 2 - 5.0 ** 2)
    # a waypoints parameter is a new route; the state is known, so its step comes back
    out = g.apply({'waypoints': [0.0, 0.0, 0.0, 100.0]}, 0.2)
    assert g.route_source == 'parameter waypoints' and out.cross_track == -10.0
    assert set(GUIDANCE_KEYS) <= {s.name for s in PARAMS}


# ----------------------------------------------------------------------------- per craft
def test_craft_defaults_container_ship_bitwise_cs2_from_its_section_rule_for_others():
    """vessel:=container_ship gives today's defaults exactly; CS2 its S-path section (one
    ship length, enclosure, circle, approach_first, 0.1 m/s); a craft without a section the
    rule 3 L / 3 L / 2 L, its service speed, sigma = U / 4."""
    from marine_gnc.loops.guidance import LENGTH_RULE, guidance_specs
    from marine_gnc.models.craft import load_craft
    ship = guidance_specs('container_ship')
    assert [(s.name, s.default) for s in ship] == [(s.name, s.default) for s in PARAMS]
    cs2 = defaults(guidance_specs('cybership2_nominal'))
    L = 1.255
    assert {k: cs2[k] for k in ('method', 'lookahead', 'enclosure_radius',
                                'acceptance_radius', 'switching', 'approach_first', 'speed',
                                'ilos_sigma')} == \
        {'method': 'enclosure', 'lookahead': L, 'enclosure_radius': L,
         'acceptance_radius': L, 'switching': 'circle', 'approach_first': True,
         'speed': 0.1, 'ilos_sigma': 0.025}
    auv = load_craft('auv')
    d = defaults(guidance_specs('auv'))
    assert (d['lookahead'], d['enclosure_radius'], d['acceptance_radius']) == \
        tuple(LENGTH_RULE[k] * auv.L for k in ('lookahead', 'enclosure_radius',
                                               'acceptance_radius'))
    assert d['speed'] == auv.service_speed and d['ilos_sigma'] == auv.service_speed / 4
    assert d['method'] == 'lookahead' and d['approach_first'] is False


def test_a_bad_defaults_section_is_refused_with_file_and_key(tmp_path):
    from marine_gnc.core.config import ConfigError, load_yaml, resolve
    from marine_gnc.loops.guidance import guidance_specs
    import yaml
    data = load_yaml(resolve('vessels', 'cybership2_nominal'))
    for bad, key in (({'speed': -1.0}, 'defaults.los_guidance.speed'),
                     ({'lookahed': 1.0}, 'defaults.los_guidance.lookahed'),
                     ({'method': 3}, 'defaults.los_guidance.method'),
                     ({'ship_lengths': {'speed': 1.0}},
                      'defaults.los_guidance.ship_lengths.speed')):
        data['defaults'] = {'los_guidance': bad}
        path = tmp_path / 'craft.yaml'
        path.write_text(yaml.safe_dump(data))
        with pytest.raises(ConfigError) as err:
            guidance_specs(str(path))
        assert err.value.key == key and err.value.file == str(path)
    with pytest.raises(ConfigError, match='no such file'):
        guidance_specs('no_such_craft')


def test_route_copies_are_ignored_an_identical_route_is_never_new():
    """A transient-local message arrives on both subscriptions: the copy is ignored, also
    when another route came in between; the same route repeated at 1 Hz is one route, and
    so is the same route re-sent minutes later (issue 25: after 5 s it was a new one); a
    route other than the last one is new; a route from the parameter in between makes the
    topic's next one new."""
    from marine_gnc.loops.guidance import PAIR_WINDOW
    g = make()
    logs = []
    g.log = lambda level, text: logs.append((level, text))
    assert not g.route_copy(b'A', 0.0)
    assert g.route_copy(b'A', 0.01)                      # the other subscription's copy
    assert not g.route_copy(b'B', 0.02)                  # A then B from one publisher ...
    assert g.route_copy(b'A', 0.03) and g.route_copy(b'B', 0.04)   # ... and their copies
    assert [lv for lv, _ in logs] == ['debug', 'debug', 'debug']
    # B repeated at 1 Hz for 20 s: one route; B again 5 s and 300 s later: still the same
    assert all(g.route_copy(b'B', 1.0 + k) for k in range(20))
    assert g.route_copy(b'B', 25.0) and g.route_copy(b'B', 325.0)
    # A again: B is the last and A is older than PAIR_WINDOW: a new route; then A is the last
    assert not g.route_copy(b'A', 330.0 + PAIR_WINDOW)
    assert g.route_copy(b'A', 340.0 + PAIR_WINDOW)
    g.forget_routes()                                    # a route from the parameter
    assert not g.route_copy(b'A', 350.0)
    nan = np.array([np.nan, 1.0]).tobytes()
    assert not g.route_copy(nan, 400.0) and g.route_copy(nan, 400.1)
    assert g.copies == 27
