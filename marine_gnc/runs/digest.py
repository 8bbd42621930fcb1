"""The digest of this ``marine_gnc``: which code and configuration a process runs.

Its own module, below both :mod:`marine_gnc.runs.cluster` (which compares the digests of a
cluster's processes) and :mod:`marine_gnc.runs.cluster_probe` (which a worker runs to report
its own): the probe imported it from ``cluster`` before, an import cycle.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from marine_gnc.core.config import config_dir


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """Short SHA-256 of this ``marine_gnc``: its Python sources and its config YAML files.

    Two processes with the same digest run the same code on the same scenario, vessel and
    parameter files.
    """
    pkg = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    files = [('pkg', p, p.relative_to(pkg)) for p in pkg.rglob('*.py')
             if '__pycache__' not in p.parts]
    cfg = config_dir()
    files += [('cfg', p, p.relative_to(cfg)) for p in cfg.rglob('*.yaml')]
    for tag, p, rel in sorted(files, key=lambda x: (x[0], str(x[2]))):
        h.update(f'{tag}/{rel}\0'.encode())
        h.update(p.read_bytes())
        h.update(b'\0')
    return h.hexdigest()[:12]
