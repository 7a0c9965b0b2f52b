"""Campaigns: parameter sweeps and Monte-Carlo studies of the closed loop on Dask (``iqv-sweep``)."""
