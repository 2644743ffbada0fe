"""Monte Carlo campaigns: dispersed missions run in batches (the batched runner), on Dask."""
