"""Fault-tolerance campaigns: many seeded fault cases per controller, and their report.

``spec`` (TOML specs), ``sampling`` (grid, Monte Carlo, Latin hypercube), ``cases`` (one
scenario file per case), ``worker`` (the FMU shipment and the task of one case), ``engine``
(dask.distributed), ``store`` (the journal and ``cases.parquet``), ``rows`` (the row
schema), ``progress`` (the bar), ``api`` (:func:`run_campaign`), ``report`` and ``stats``
(the report); every default in ``defaults``.
"""
