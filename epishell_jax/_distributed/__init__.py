"""Work cut into chunks of lanes and run as tasks on a Dask cluster (`client=`)."""
