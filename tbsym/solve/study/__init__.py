"""Parameter studies: sweep files, case tasks, serial or Dask execution, the combined sweep.nc and its figures."""
