"""Configuration files: locating ``config/``, loading YAML, errors that name file and key.

Pure Python (PyYAML + numpy), no ROS. The installed package's share directory is found
through the ament index when it is there (``colcon build``), else the source tree is used.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import yaml


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads YAML 1.2 floats such as ``6.0e6`` (PyYAML needs ``6.0e+6``)."""


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'''^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+][0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$''', re.X),
    list('-+0123456789.'))


class ConfigError(ValueError):
    """A configuration value is missing or invalid; the message names file and key."""

    def __init__(self, file: str | Path, key: str, reason: str):
        self.file = str(file)
        self.key = key
        self.reason = reason
        super().__init__(f'{self.file}: key "{key}": {reason}')


def config_dir() -> Path:
    """Directory holding ``vessels/``, ``scenarios/`` and the node parameter files."""
    here = Path(__file__).resolve().parents[2] / 'config'
    if (here / 'vessels').is_dir():     # source tree (venv runs, tests)
        return here
    try:
        # lazy: ament_index_python only in a ROS install, not in the venv
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('marine_gnc')) / 'config'
    except Exception:  # noqa: BLE001 - any failure means: not installed through ament
        return here


def resolve(kind: str, name: str) -> Path:
    """Path of a config file given a bare name (``supply_vessel``) or a path.

    Parameters
    ----------
    kind : str
        Sub-directory of ``config/``: ``vessels`` or ``scenarios``.
    name : str
        A file name without extension, a file name, or a path to a YAML file.
    """
    p = Path(name)
    if p.suffix in ('.yaml', '.yml') and p.is_file():
        return p
    base = config_dir() / kind
    for cand in (base / name, base / f'{name}.yaml', base / f'{name}.yml'):
        if cand.is_file():
            return cand
    known = sorted(x.stem for x in base.glob('*.yaml')) if base.is_dir() else []
    # a name given with its extension or a directory is reported as given
    missing = p if p.suffix in ('.yaml', '.yml') or len(p.parts) > 1 else base / f'{name}.yaml'
    raise ConfigError(missing, kind,
                      f'no such file; known {kind}: {", ".join(known) or "none"}')


def load_yaml(path: str | Path) -> dict:
    """Read a YAML mapping; a syntax error or a non-mapping names the file."""
    path = Path(path)
    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.load(f, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except OSError as exc:
        raise ConfigError(path, '<file>', f'cannot read: {exc.strerror}') from exc
    except yaml.YAMLError as exc:      # one line: the problem and where
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        what = getattr(exc, 'problem', None) or ' '.join(str(exc).split())
        raise ConfigError(path, '<file>', f'YAML syntax error{where}: {what}') from exc
    if not isinstance(data, dict):
        raise ConfigError(path, '<root>', 'expected a mapping at the top level')
    return data


class Section:
    """A view on a mapping that reads typed values and reports errors with file and key.

    Examples
    --------
    >>> s = Section({'main': {'L': 76.2}}, 'vessel.yaml')
    >>> s.sub('main').number('L', positive=True)
    76.2
    """

    def __init__(self, data: dict, file: str | Path, prefix: str = ''):
        self.data = data
        self.file = str(file)
        self.prefix = prefix

    def key(self, k: str) -> str:
        """Full dotted key of ``k`` for messages."""
        return f'{self.prefix}{k}'

    def error(self, k: str, reason: str) -> ConfigError:
        """A :class:`ConfigError` for key ``k``."""
        return ConfigError(self.file, self.key(k), reason)

    def has(self, k: str) -> bool:
        """True when ``k`` is present."""
        return k in self.data

    def raw(self, k: str, default: Any = ...) -> Any:
        """The value of ``k`` as stored; missing and no default is an error."""
        if k not in self.data:
            if default is ...:
                raise self.error(k, 'missing')
            return default
        return self.data[k]

    def sub(self, k: str, default: Any = ...) -> 'Section':
        """A nested mapping."""
        v = self.raw(k, {} if default is not ... else default)
        if not isinstance(v, dict):
            raise self.error(k, f'expected a mapping, got {type(v).__name__}')
        return Section(v, self.file, f'{self.key(k)}.')

    def items(self, k: str) -> list['Section']:
        """A list of mappings, each as a Section keyed ``k[i]``."""
        v = self.raw(k)
        if not isinstance(v, list) or not v:
            raise self.error(k, 'expected a non-empty list')
        out = []
        for i, item in enumerate(v):
            if not isinstance(item, dict):
                raise self.error(f'{k}[{i}]', 'expected a mapping')
            out.append(Section(item, self.file, f'{self.key(k)}[{i}].'))
        return out

    def number(self, k: str, default: Any = ..., *, positive: bool = False,
               nonneg: bool = False, lo: float | None = None, hi: float | None = None) -> float:
        """A finite float, optionally bounded."""
        v = self.raw(k, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.error(k, f'expected a number, got {v!r}')
        v = float(v)
        if not math.isfinite(v):
            raise self.error(k, f'must be finite, got {v}')
        if positive and not v > 0:
            raise self.error(k, f'must be > 0, got {v}')
        if nonneg and v < 0:
            raise self.error(k, f'must be >= 0, got {v}')
        if lo is not None and v < lo:
            raise self.error(k, f'must be >= {lo}, got {v}')
        if hi is not None and v > hi:
            raise self.error(k, f'must be <= {hi}, got {v}')
        return v

    def string(self, k: str, default: Any = ..., choices: Iterable[str] | None = None) -> str:
        """A string, optionally one of ``choices``."""
        v = self.raw(k, default)
        if not isinstance(v, str):
            raise self.error(k, f'expected a string, got {v!r}')
        if choices is not None and v not in choices:
            raise self.error(k, f'must be one of {sorted(choices)}, got "{v}"')
        return v

    def boolean(self, k: str, default: Any = ...) -> bool:
        """A boolean."""
        v = self.raw(k, default)
        if not isinstance(v, bool):
            raise self.error(k, f'expected true or false, got {v!r}')
        return v

    def array(self, k: str, shape: Sequence[int] | None = None, default: Any = ...) -> np.ndarray:
        """A finite float array of the given shape."""
        v = self.raw(k, default)
        try:
            a = np.array(v, dtype=float)
        except (TypeError, ValueError):
            raise self.error(k, f'expected a numeric array, got {v!r}') from None
        if shape is not None and a.shape != tuple(shape):
            raise self.error(k, f'expected shape {tuple(shape)}, got {a.shape}')
        if not np.all(np.isfinite(a)):
            raise self.error(k, 'must be finite')
        return a
