"""Monte Carlo campaigns (``f16-gcs campaign``): specs, sampling, the Dask engine, Parquet
results and plots. Nothing is imported here: each module imports what it needs when used."""
