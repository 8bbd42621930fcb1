"""What a Dask scheduler or worker can import: sent to them by value (no marine_gnc needed).

:mod:`marine_gnc.runs.cluster` registers this module with cloudpickle *by value*, so a
process without ``marine_gnc`` on its path can still unpickle and run :func:`probe` and say
that it cannot import the package (instead of failing to deserialise the call).
"""

from __future__ import annotations


def probe() -> dict:
    """This process: host, pid, Python, and the ``marine_gnc`` it imports (or the error).

    Returns
    -------
    dict
        ``host``, ``pid``, ``python`` (sys.executable), ``version`` and ``code`` (the
        package's version and source digest, None when it does not import), ``error``.
    """
    # imported here, not at module level: cloudpickle sends this function by value to a
    # process that may lack marine_gnc, and it must run there on its own
    import os  # in the probe: sent by value
    import socket  # in the probe: sent by value
    import sys  # in the probe: sent by value
    out = {'host': socket.gethostname(), 'pid': os.getpid(), 'python': sys.executable,
           'version': None, 'code': None, 'error': ''}
    try:
        import marine_gnc  # in the try: a worker without the package reports the error
        from marine_gnc.runs.digest import code_digest  # likewise
        out['version'] = marine_gnc.__version__
        out['code'] = code_digest()
    except Exception as exc:   # noqa: BLE001 - reported to the client, one line
        out['error'] = f'{type(exc).__name__}: {exc}'.splitlines()[0]
    return out
