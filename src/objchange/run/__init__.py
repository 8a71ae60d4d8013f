"""Running experiments: the spec, image and pair tasks, serial / process / Dask executors."""
