"""Monte Carlo campaigns: many dispersed missions, run as batches on Dask (issue 15)."""
