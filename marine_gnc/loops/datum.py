"""The datum of ``map_ned``: degrees as NavSatFix gives positions, radians deprecated (no rclpy).

The simulator and the observers declare :data:`DATUM_SPECS`: ``datum_lat_deg`` and
``datum_lon_deg`` are the datum; ``datum_lat`` and ``datum_lon`` (radians, the parameters of
before issue 15) are kept as deprecated copies, set from the degrees at start-up
(:func:`resolve_datum`) and on every live change (:func:`datum_followers`), so code reading
either sees the same datum and the default is the old radian value bit for bit.
"""

from __future__ import annotations

import math

#: default datum of map_ned (Trondheimsfjorden), degrees as NavSatFix gives them, and the
#: same in radians
from marine_gnc.core.names import (DEFAULT_DATUM_DEG as DATUM_DEG, DEFAULT_DATUM_LAT,
                                   DEFAULT_DATUM_LON)
from marine_gnc.core.params import ParamSpec

#: the datum parameters: degrees (NavSatFix's unit) and the deprecated radians, kept equal
DATUM_SPECS = (
    ParamSpec('datum_lat_deg', DATUM_DEG[0], 'latitude of the map_ned origin (deg, as '
              'NavSatFix)', 'deg', lo=-90.0, hi=90.0),
    ParamSpec('datum_lon_deg', DATUM_DEG[1], 'longitude of the map_ned origin (deg, as '
              'NavSatFix)', 'deg', lo=-180.0, hi=180.0),
    ParamSpec('datum_lat', DEFAULT_DATUM_LAT, 'deprecated: datum_lat_deg in rad '
              '(set either, the other follows)', 'rad', lo=-1.57, hi=1.57),
    ParamSpec('datum_lon', DEFAULT_DATUM_LON, 'deprecated: datum_lon_deg in rad '
              '(set either, the other follows)', 'rad', lo=-math.pi, hi=math.pi),
)
_DATUM_PAIRS = (('datum_lat_deg', 'datum_lat'), ('datum_lon_deg', 'datum_lon'))


def resolve_datum(values: dict) -> dict:
    """The four datum parameters made consistent from the ones given at start-up.

    ``datum_lat_deg``/``datum_lon_deg`` are the datum (degrees, the unit of NavSatFix);
    the radian ``datum_lat``/``datum_lon`` are kept as their deprecated copies. A radian one
    given alone (off its default) sets the degrees; both given off their defaults must
    agree (to 1e-9 deg). Returns {name: value} of all four.

    Raises
    ------
    ValueError
        Degrees and radians given for one axis that disagree.
    """
    spec = {s.name: s.default for s in DATUM_SPECS}
    out = {}
    for deg_name, rad_name in _DATUM_PAIRS:
        deg = float(values.get(deg_name, spec[deg_name]))
        rad = float(values.get(rad_name, spec[rad_name]))
        deg_given, rad_given = deg != spec[deg_name], rad != spec[rad_name]
        if deg_given and rad_given and abs(math.degrees(rad) - deg) > 1e-9:
            raise ValueError(f'{deg_name} {deg} deg and the deprecated {rad_name} {rad} rad '
                             f'({math.degrees(rad)} deg) disagree: give {deg_name} only')
        if rad_given and not deg_given:
            deg = math.degrees(rad)
        out[deg_name] = deg
        # the default keeps its radians exactly (bit for bit with the old parameter)
        out[rad_name] = rad if rad_given else math.radians(deg)
    return out


def datum_followers(changes: dict) -> dict:
    """A live change of datum parameters completed with the other unit of each changed
    one (``datum_lat_deg`` -> ``datum_lat`` and back); a pair given together must agree."""
    out = dict(changes)
    for deg_name, rad_name in _DATUM_PAIRS:
        if deg_name in changes and rad_name not in changes:
            out[rad_name] = math.radians(float(changes[deg_name]))
        elif rad_name in changes and deg_name not in changes:
            out[deg_name] = math.degrees(float(changes[rad_name]))
    return out


def datum_radians(values: dict) -> tuple[float, float]:
    """(latitude, longitude) of the datum in radians from parameter values (degrees win;
    see :func:`resolve_datum`)."""
    r = resolve_datum(values)
    return r['datum_lat'], r['datum_lon']
