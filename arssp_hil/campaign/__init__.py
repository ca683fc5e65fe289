"""Campaigns (`arssp-hil sweep`): Monte-Carlo and grid sweeps of a protocol over profile parameters,
on local worker processes or a Dask distributed cluster."""
