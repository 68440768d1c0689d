"""Fleet compass health: every log of a fleet checked on a Dask cluster.

``health`` (one log's rows), ``checks`` (the measurements), ``limits`` (the
thresholds and their sources), ``schema`` (the table), ``store`` (Parquet
partitions), ``discover`` (which files), ``engine`` (the Dask run), ``report``
(the HTML page).
"""
