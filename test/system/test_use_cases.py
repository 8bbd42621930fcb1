"""Every use case's parameter file through the scenario runner (issue 15 acceptance 2).

Each launch file of ``launch/`` starts its use case's nodes with ``config/params/<use
case>.yaml``; the scenarios below name the same file (``params: <use case>``), so what the
launch files start is what runs here, where ``ros2 launch`` is not installed. The DP use
cases are run by other tests through the same files: ``dp_demo`` (test_closed_loop_dp.py,
test_golden.py, test_stack.py, test_bags.py) and ``dp_passive`` (the separation_principle
golden run of test_golden.py, bit for bit across processes). The runs here are composed in
the runner's process (the parameters from the same files, read by rcl), except ``auv_depth``,
which runs one process per node with ``--params-file`` and the ground-truth remap.
Lockstep simulated time throughout.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
import yaml

from marine_gnc.runs import analysis
from marine_gnc.runs.scenario import load_scenario

pytestmark = [pytest.mark.slow, pytest.mark.paced]

REPO = Path(__file__).resolve().parents[2]


def run(name, out, *extra, composed=True, timeout=300):
    """The scenario runner on ``name`` (a scenario or a YAML path); (exit code, summary)."""
    args = [sys.executable, '-m', 'marine_gnc.nodes.scenario', str(name), '--output',
            str(out), '--quiet', '--no-plot'] + (['--composed'] if composed else []) + \
        list(extra)
    proc = subprocess.run(args, capture_output=True, text=True, timeout=timeout, cwd=REPO)
    path = out / 'summary.json'
    assert path.exists(), proc.stdout[-3000:] + proc.stderr[-3000:]
    summary = json.loads(path.read_text())
    assert 'error' not in summary, (summary['error'], proc.stdout[-3000:])
    return proc.returncode, summary


def _criteria(s):
    return {k: round(v['value'], 4) for k, v in s['criteria'].items()}


def test_container_autopilot(tmp_path):
    """20 deg heading step, pid (the params file's law): overshoot < 5 %, settled."""
    code, s = run('container_autopilot', tmp_path)
    ap = s['autopilot']
    print(f'\ncontainer_autopilot: {_criteria(s)}; final heading {ap["psi_final_deg"]:.1f} deg, '
          f'rudder {ap.get("rudder")}')
    assert code == 0 and s['pass'] and s['use_case'] == 'container_autopilot'
    assert s['law'] == 'pid'
    assert ap['psi_final_deg'] == 20.0 or math.isclose(ap['psi_final_deg'], 20.0)
    assert ap['overshoot_pct'] < 5.0


def test_auv_depth_across_processes(tmp_path):
    """10 m depth change with the nodes in their own processes (``--params-file`` of the use
    case, then the run's own; ``state/odom:=ground_truth/odom``): overshoot < 5 %, the last
    10 s within 0.1 m."""
    code, s = run('auv_depth', tmp_path, composed=False)
    d = s['depth']
    print(f'\nauv_depth (processes): {_criteria(s)}; final depth {d["final_depth"]:.3f} m')
    assert code == 0 and s['pass'] and not s['composed']
    assert d['setpoint'] == 10.0 and abs(d['start']) < 0.5
    assert d['overshoot_fraction'] < 0.05 and d['final_error_max'] < 0.1
    log = (tmp_path / 'simulator.log').read_text()
    assert 'configuration error' not in log


def test_cs2_spath(tmp_path):
    """The 8 waypoints in order; cross-track RMS on the long leg after 30 s < 0.05 m."""
    code, s = run('cs2_spath_nodes', tmp_path)
    r = s['route']
    print(f'\ncs2_spath: targets {r["targets"]}, {_criteria(s)}; per leg '
          f'{ {k: round(v["rms"], 4) for k, v in r["legs"].items()} }')
    assert code == 0 and s['pass']
    assert r['reached_in_order'] == 8 and r['finished']
    assert r['legs']['4']['rms'] < 0.05 and r['legs']['4']['samples'] > 100


def test_container_route(tmp_path):
    """The 4 waypoints of container_route.yaml in order; legs 2 and 3 settled within one
    ship length (RMS after 300 s on them)."""
    code, s = run('container_route_nodes', tmp_path, timeout=400)
    r = s['route']
    print(f'\ncontainer_route: targets {r["targets"]}, {_criteria(s)}; per leg RMS '
          f'{ {k: round(v["rms"], 1) for k, v in r["legs"].items()} } m')
    assert code == 0 and s['pass']
    assert r['targets'] == [1, 2, 3, -1] and r['reached_in_order'] == 4
    assert r['legs']['2']['rms'] < 175.0 and r['legs']['3']['rms'] < 175.0


def test_rrd_waves_reduces_roll_out_of_the_box(tmp_path):
    """The rrd_waves params file puts the container ship in the documented quartering seas:
    with the controller's defaults (roll damping on) the roll-rate standard deviation is
    at least 40 % below the autopilot-only run of the same seed (13.135)."""
    code, on = run('rrd_waves', tmp_path / 'on')
    code_off, off = run('rrd_waves', tmp_path / 'off', '--set', 'rrd_controller.enabled=false')
    assert code == 0 and on['pass']
    run_on = analysis.read_run(tmp_path / 'on' / 'bag')
    run_off = analysis.read_run(tmp_path / 'off' / 'bag')
    sk = analysis.summarize(run_on, run_off)['seakeeping']
    sk_off = off['seakeeping']
    print(f'\nrrd_waves: roll RMS {sk_off["roll_rms_deg"]:.2f} deg without RRD, '
          f'{sk["roll_rms_deg"]:.2f} deg with; roll-rate std '
          f'{sk["baseline_roll_rate_std_deg_s"]:.3f} -> {sk["roll_rate_std_deg_s"]:.3f} deg/s: '
          f'reduction {sk["roll_reduction_pct"]:.1f} %')
    # the waves excite roll: well above the calm-water roll of the sensor noise
    assert sk_off['roll_rms_deg'] > 1.0
    assert sk['roll_reduction_pct'] > 40.0
    assert sk['roll_rms_deg'] < 0.8 * sk_off['roll_rms_deg']


def test_wopc_turns_the_bow_into_the_weather(tmp_path):
    """wopc_turning_weather shortened to 700 s (before the weather turns): the position
    held within 2 m (p95 over 400-700 s) with the heading into the weather (30 deg)."""
    sc = yaml.safe_load((REPO / 'config' / 'scenarios' / 'wopc_turning_weather.yaml')
                        .read_text())
    sc['name'] = 'wopc_short'
    sc['duration'] = 700.0
    sc['timeline'] = sc['timeline'][:1]
    sc['criteria']['window'] = [400.0, 700.0]
    path = tmp_path / 'wopc_short.yaml'
    path.write_text(yaml.safe_dump(sc))
    assert load_scenario(str(path)).use_case == 'wopc'
    code, s = run(path, tmp_path / 'out')
    r = analysis.read_run(tmp_path / 'out' / 'bag')
    t = np.asarray(r.rec.gt_t)
    psi = np.asarray(r.rec.gt_eta)[(t >= 400.0), 2]
    mean_deg = math.degrees(math.atan2(np.mean(np.sin(psi)), np.mean(np.cos(psi))))
    print(f'\nwopc: position p95 {s["dp"]["position_error_p95"]:.3f} m, mean heading '
          f'{mean_deg:.1f} deg (weather from 30 deg), {_criteria(s)}')
    assert code == 0 and s['pass'] and s['law'] == 'wopc'
    assert s['dp']['position_error_p95'] < 2.0
    assert abs(mean_deg - 30.0) < 10.0
