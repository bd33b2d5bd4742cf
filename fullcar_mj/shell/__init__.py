"""The command-line shell that the jobs share: options and one-line errors (cli), outputs with
their metadata (output), figures (figures), rerun recordings written (rerun_log) and read as the
source of an analysis (recorded), the runner of scans in this process or on Dask (runner), and the
2-D maps' grid and zarr store (maps).
"""
