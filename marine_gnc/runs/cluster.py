"""The Dask cluster of a campaign or a Level 3 search: checked address, embedded or external
cluster, dashboard, and a check that every machine runs this ``marine_gnc``.

:func:`connect` is the one place the runners create a Dask client:

- an embedded ``LocalCluster`` (``workers`` processes, one thread each) with its dashboard on
  a free port by default, or
- a running scheduler (``tcp://HOST:PORT`` or ``tls://HOST:PORT``; TLS from a
  :class:`distributed.security.Security` built by :func:`security` or from Dask's
  ``distributed.comm.tls`` configuration), after which the scheduler and every worker are
  asked (:func:`marine_gnc.runs.cluster_probe.probe`, sent by value) which ``marine_gnc``
  they import: a machine that cannot import it, or imports another version or other code
  (:func:`code_digest`), is named in a one-line :class:`ClusterError` with what to run there.

:func:`single_blas_thread` is what every runner calls first: one BLAS / OpenMP thread, so a
run's floating point does not depend on the thread count of the process it runs in (Dask's
nannies set the same environment variables for their workers).
"""

from __future__ import annotations

from dataclasses import dataclass
import logging
import os
from pathlib import Path
import signal
from typing import Any
from urllib.parse import urlsplit

import marine_gnc
from marine_gnc.runs import cluster_probe
from marine_gnc.runs.digest import code_digest

#: Environment variables that fix the thread count of OpenBLAS, MKL and OpenMP
BLAS_VARS = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')
SCHEMES = ('tcp', 'tls')
#: Dask settings of the embedded cluster's workers: no statistical profiler (its history
#: grows by the second) and short developer logs, so that a worker's memory stays flat over
#: thousands of cases (bench/bench_campaign_memory.py)
WORKER_CONFIG = {'distributed.worker.profile.enabled': False,
                 'distributed.admin.low-level-log-length': 50,
                 'distributed.admin.log-length': 100}
#: What to run on a machine that cannot import this marine_gnc (doc/campaigns.md)
FIX = ('on those machines start the dask processes from the same checkout or install as the '
       'client (source install/local_setup.bash, or pip install the package, or run '
       '`python -m distributed.cli.dask_worker` in the checkout), then connect again; '
       'see doc/campaigns.md')


class ClusterError(ValueError):
    """A scheduler address, worker count or cluster that cannot run the campaign: one line."""


_BLAS_DONE = False


def single_blas_thread() -> None:
    """One BLAS / OpenMP thread in this process and in the processes it starts.

    Sets :data:`BLAS_VARS` to 1 in ``os.environ`` (inherited by child processes, read by a
    BLAS loaded later) and limits the BLAS already loaded with ``threadpoolctl``. Idempotent.
    """
    global _BLAS_DONE
    for k in BLAS_VARS:
        os.environ[k] = '1'
    if _BLAS_DONE:
        return
    try:
        from threadpoolctl import threadpool_limits  # optional, and only on the first call
    except ImportError:        # the environment variables still hold for what loads later
        return
    threadpool_limits(1)
    _BLAS_DONE = True


def check_address(address: str) -> str:
    """A scheduler address ``tcp://HOST:PORT`` or ``tls://HOST:PORT``, as given.

    Raises
    ------
    ClusterError
        Not of that form (one line naming the address).
    """
    text = str(address).strip()
    try:
        u = urlsplit(text)
        port = u.port
    except ValueError:
        u, port = None, None
    if u is None or u.scheme not in SCHEMES or not u.hostname or port is None \
            or u.path not in ('', '/') or u.query or u.fragment:
        raise ClusterError(f'--scheduler {address!r}: expected tcp://HOST:PORT or '
                           'tls://HOST:PORT (the address `dask scheduler` prints)')
    return text


def security(ca_file: str | None = None, cert: str | None = None,
             key: str | None = None) -> Any:
    """A TLS :class:`distributed.security.Security` from PEM files, or None when none given.

    Parameters
    ----------
    ca_file : str, optional
        CA certificate that signed the scheduler's and workers' certificates.
    cert, key : str, optional
        This client's certificate and private key (``key`` may be omitted when ``cert``
        holds both).

    Raises
    ------
    ClusterError
        A file that does not exist, or a certificate without a CA (named).
    """
    if ca_file is None and cert is None and key is None:
        return None
    for opt, p in (('--tls-ca-file', ca_file), ('--tls-cert', cert), ('--tls-key', key)):
        if p is not None and not Path(p).is_file():
            raise ClusterError(f'{opt} {p}: no such file')
    if ca_file is None or cert is None:
        raise ClusterError('TLS needs --tls-ca-file and --tls-cert (and --tls-key unless the '
                           'certificate file holds the key)')
    from distributed.security import Security  # lazy: Dask's stack only for TLS
    return Security(tls_ca_file=ca_file, tls_client_cert=cert, tls_client_key=key,
                    require_encryption=True)


@dataclass
class Connection:
    """A connected Dask client and, for an embedded cluster, the cluster it owns."""

    client: Any
    cluster: Any = None
    dashboard: str | None = None

    def close(self) -> None:
        """Close the client, then the embedded cluster (quietly: this may run after Ctrl-C)."""
        quiet = [logging.getLogger(n) for n in ('distributed', 'tornado', 'asyncio')]
        levels = [lg.level for lg in quiet]
        for lg in quiet:
            lg.setLevel(logging.CRITICAL)
        try:
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()
        finally:
            for lg, lv in zip(quiet, levels):
                lg.setLevel(lv)

    def __enter__(self) -> Connection:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _probe_all(client) -> dict:
    """{'scheduler ADDR' or 'worker ADDR': probe()} of every process of the cluster."""
    import cloudpickle  # lazy: Dask's stack, only to probe an external cluster
    cloudpickle.register_pickle_by_value(cluster_probe)
    out = {f'scheduler {client.scheduler.address}': client.run_on_scheduler(cluster_probe.probe)}
    for addr, res in client.run(cluster_probe.probe, on_error='return').items():
        out[f'worker {addr}'] = res if isinstance(res, dict) else {
            'host': '?', 'python': '?', 'version': None, 'code': None,
            'error': f'{type(res).__name__}: {res}'.splitlines()[0]}
    return out


def check_versions(client) -> None:
    """Refuse a cluster whose scheduler or a worker does not import this ``marine_gnc``.

    Raises
    ------
    ClusterError
        One line naming every process that cannot import the package or imports another
        version or other code, and what to run there.
    """
    want = (marine_gnc.__version__, code_digest())
    bad = []
    for who, r in _probe_all(client).items():
        if r['version'] is None:
            bad.append(f'{who} ({r["host"]}, {r["python"]}): {r["error"]}')
        elif (r['version'], r['code']) != want:
            bad.append(f'{who} ({r["host"]}, {r["python"]}): marine_gnc {r["version"]} '
                       f'code {r["code"]}')
    if bad:
        raise ClusterError(f'the cluster does not run this marine_gnc {want[0]} (code '
                           f'{want[1]}): ' + '; '.join(bad) + '; ' + FIX)


def connect(scheduler: str | None = None, workers: int = 2, dashboard: bool = True,
            tls: Any = None, timeout: float = 10.0, check: bool = True) -> Connection:
    """A Dask client on an embedded ``LocalCluster`` or on a running scheduler.

    Parameters
    ----------
    scheduler : str, optional
        ``tcp://HOST:PORT`` or ``tls://HOST:PORT`` of a running scheduler; None for an
        embedded cluster.
    workers : int
        Processes of the embedded cluster (one thread each), at least 1.
    dashboard : bool
        The embedded cluster's dashboard on a free port (its address in
        ``Connection.dashboard``); an external scheduler's dashboard address is reported
        when it serves one.
    tls : distributed.security.Security, optional
        TLS settings (:func:`security`); by default Dask's configuration.
    timeout : float
        Seconds to wait for the scheduler to answer and for a first worker to join.
    check : bool
        Run :func:`check_versions` on an external cluster.

    Raises
    ------
    ClusterError
        A bad worker count or address, an unreachable scheduler, no worker, or a machine
        without this marine_gnc: one line.
    """
    # lazy: Dask (~0.15 s) only here; every runner imports this module for single_blas_thread
    from dask.distributed import Client
    if scheduler is None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ClusterError(f'--workers {workers!r}: expected a positive number of '
                               'worker processes')
        import dask  # lazy: as Client above
        from dask.distributed import LocalCluster  # lazy: as Client above
        # the workers ignore SIGINT (inherited through spawn): Ctrl-C reaches this process
        # only, which closes the cluster, instead of a traceback from every worker
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            with dask.config.set(WORKER_CONFIG):
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=':0' if dashboard else None,
                                       silence_logs=logging.ERROR)
        finally:
            signal.signal(signal.SIGINT, old)
        client = Client(cluster)
        return Connection(client, cluster, client.dashboard_link if dashboard else None)
    address = check_address(scheduler)
    if address.startswith('tls://') and tls is None:
        import dask  # lazy: as Client above
        if not dask.config.get('distributed.comm.tls.ca-file', None):
            raise ClusterError(f'--scheduler {address}: a tls:// address needs --tls-ca-file '
                               'and --tls-cert (or distributed.comm.tls in the Dask config)')
    try:
        kw = {'security': tls} if tls is not None else {}
        client = Client(address, timeout=timeout, **kw)
    except (OSError, TimeoutError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ClusterError(f'--scheduler {address}: no scheduler answered within '
                           f'{timeout:g} s ({msg})') from None
    conn = Connection(client)
    try:
        try:
            client.wait_for_workers(1, timeout=timeout)
        except TimeoutError:
            raise ClusterError(f'--scheduler {address}: no worker joined within {timeout:g} s '
                               f'(start some: dask worker {address} --nthreads 1)') from None
        if check:
            check_versions(client)
        if dashboard:
            info = client.scheduler_info().get('services', {})
            conn.dashboard = client.dashboard_link if 'dashboard' in info else None
    except BaseException:
        conn.close()
        raise
    return conn
