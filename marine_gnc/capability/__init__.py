"""DP capability: ``level1`` (the model balance, loads, Beaufort table), ``dnv`` (the
DNV-ST-0111 Levels 1 and 2), ``dnv_st_0111`` (the standard's formulas and tables), ``level3``
(time-domain simulation of the whole DP loop), ``report`` (plots and reports)."""
