# DP capability Level 1 environment: the Beaufort table of DNV-ST-0111.
#
# Source
#   DNV-ST-0111 "Assessment of station keeping capability of dynamic positioning vessels",
#   Edition December 2021 (DNV AS), Table 2-1 (Level 1 environmental conditions, one row per
#   DP capability number = Beaufort number 0-11; Beaufort 12 has no DP capability number).
#   The standard's PDF could not be opened from this machine. The rows agree with two public
#   implementations of DNV-ST-0111 Level 1 (WilliamBoland1/Prosjektoppgave_Collab
#   dp_capability/standard.py, which says its tables were checked against the PDF, and
#   valdesvj/dpcap47.pg5 src/dpcap.c) and with the transcription this file first came from
#   (doc/capability.md, "Sources and what is not confirmed"):
#     * the current column: 0 / 0.25 / 0.50 m/s at Beaufort 0 / 1 / 2 and 0.75 m/s from
#       Beaufort 3 up;
#     * dynamic_factor 1.25 ([3.2.2]: multiplies the sum of wind, current and wave loads);
#     * tp is the peak period of the standard's wave spectrum ([3.3.3] gives
#       Tp = 1.4049 Tz); Beaufort 0 has no period (NA).
#   wind_speed is the upper limit of the Beaufort band: mean wind speed 10 m above the sea,
#   one-hour mean (m/s). A vessel that holds the row of Beaufort n has DP capability number n.
#
# How marine_gnc uses it (marine_gnc/capability/level1.py)
#   Between rows the weather is interpolated linearly in the wind speed (Hs, Tp, current),
#   so the search can run on a continuous wind speed. That interpolation is this package's
#   choice; the standard only asks for the integer rows. Wind, waves and current all come
#   from the same direction, as in Level 1.
# Units: SI (m/s, m, s).
name: dnv_st_0111_level1
source: "DNV-ST-0111 (Edition December 2021), Table 2-1"
dynamic_factor: 1.25        # [3.2.2] of the standard (two transcriptions agree)
rows:
  - {beaufort: 0, name: calm, wind_speed: 0.0, hs: 0.0, tp: null, current: 0.0}
  - {beaufort: 1, name: light air, wind_speed: 1.5, hs: 0.1, tp: 3.5, current: 0.25}
  - {beaufort: 2, name: light breeze, wind_speed: 3.4, hs: 0.4, tp: 4.5, current: 0.50}
  - {beaufort: 3, name: gentle breeze, wind_speed: 5.4, hs: 0.8, tp: 5.5, current: 0.75}
  - {beaufort: 4, name: moderate breeze, wind_speed: 7.9, hs: 1.3, tp: 6.5, current: 0.75}
  - {beaufort: 5, name: fresh breeze, wind_speed: 10.7, hs: 2.1, tp: 7.5, current: 0.75}
  - {beaufort: 6, name: strong breeze, wind_speed: 13.8, hs: 3.1, tp: 8.5, current: 0.75}
  - {beaufort: 7, name: near gale, wind_speed: 17.1, hs: 4.2, tp: 9.0, current: 0.75}
  - {beaufort: 8, name: gale, wind_speed: 20.7, hs: 5.7, tp: 10.0, current: 0.75}
  - {beaufort: 9, name: strong gale, wind_speed: 24.4, hs: 7.4, tp: 10.5, current: 0.75}
  - {beaufort: 10, name: storm, wind_speed: 28.4, hs: 9.5, tp: 11.5, current: 0.75}
  - {beaufort: 11, name: violent storm, wind_speed: 32.6, hs: 12.1, tp: 12.0, current: 0.75}
