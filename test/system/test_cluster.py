"""Issue 26: the shared Dask connection of the campaign and Level 3 runners
(:mod:`marine_gnc.runs.cluster`): checked scheduler addresses and TLS files, one BLAS thread,
the embedded cluster's dashboard, the version probe, Level 3's bad scheduler in one line."""

from __future__ import annotations

import os
import urllib.request

import pytest

from marine_gnc.runs import cluster


@pytest.mark.parametrize('address', ['tcp://127.0.0.1:8786', 'tls://sched.example.org:8786',
                                     'tcp://[::1]:8786', ' tcp://10.0.0.2:1 '])
def test_addresses_accepted(address):
    assert cluster.check_address(address) == address.strip()


@pytest.mark.parametrize('address', ['nonsense', 'http://127.0.0.1:8786', 'tcp://127.0.0.1',
                                     'tcp://:8786', 'tcp://127.0.0.1:99999',
                                     'tcp://127.0.0.1:8786/x', 'inproc://x', ''])
def test_addresses_refused_in_one_line(address):
    with pytest.raises(cluster.ClusterError) as err:
        cluster.check_address(address)
    msg = str(err.value)
    assert '\n' not in msg and repr(address) in msg and 'tcp://HOST:PORT' in msg, msg


def test_tls_settings(tmp_path):
    assert cluster.security() is None
    with pytest.raises(cluster.ClusterError, match='--tls-cert /nonexistent.pem: no such file'):
        cluster.security(None, '/nonexistent.pem')
    ca = tmp_path / 'ca.pem'
    ca.write_text('x')
    with pytest.raises(cluster.ClusterError, match='needs --tls-ca-file and --tls-cert'):
        cluster.security(str(ca))
    sec = cluster.security(str(ca), str(ca), str(ca))
    assert sec.require_encryption and sec.tls_ca_file == str(ca)
    assert sec.tls_client_cert == str(ca) and sec.tls_client_key == str(ca)


@pytest.mark.parametrize('workers', [0, -1, 1.5, True])
def test_bad_worker_counts(workers):
    with pytest.raises(cluster.ClusterError, match='expected a positive number'):
        cluster.connect(None, workers)


def test_single_blas_thread():
    from threadpoolctl import threadpool_info
    import numpy as np
    np.ones((64, 64)) @ np.ones((64, 64))      # BLAS loaded
    cluster.single_blas_thread()
    assert all(os.environ[k] == '1' for k in cluster.BLAS_VARS)
    blas = [i for i in threadpool_info() if i['user_api'] == 'blas']
    assert blas and all(i['num_threads'] == 1 for i in blas), blas


def test_embedded_cluster_serves_its_dashboard_and_runs_this_package():
    with cluster.connect(None, 1, dashboard=True) as conn:
        assert conn.dashboard.startswith('http://127.0.0.1:'), conn.dashboard
        with urllib.request.urlopen(conn.dashboard, timeout=30) as r:
            body = r.read().decode()
        assert r.status == 200 and 'needs bokeh' not in body
        cluster.check_versions(conn.client)          # raises if a worker differs
        probes = cluster._probe_all(conn.client)
        assert len(probes) == 2 and all(p['code'] == cluster.code_digest()
                                        for p in probes.values())
    with cluster.connect(None, 1, dashboard=False) as conn:
        assert conn.dashboard is None


def test_capability_l3_refuses_a_bad_scheduler_in_one_line(tmp_path, capsys):
    from marine_gnc.nodes import capability_l3 as cli
    for address, words in (('nonsense', 'tcp://HOST:PORT'),
                           ('tcp://127.0.0.1:1', 'no scheduler answered')):
        assert cli.main(['--scheduler', address, '--directions', '0', '-o', str(tmp_path),
                         '--quiet']) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err, err
