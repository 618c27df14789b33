"""The robustness study: the designed controller, unchanged, on many drawn plants.

:mod:`.study` runs it and summarises the rows; :mod:`.engine` evaluates one sample (its loop and
its margins, :mod:`.margins`, its simulation, :mod:`.sim`); :mod:`.executor` runs the chunks here,
in a process pool or on Dask; :mod:`.table` streams the rows to CSV.
"""
