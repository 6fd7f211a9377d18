"""Where jobs run: the local spawn pool and its worker processes, or a Dask cluster."""
