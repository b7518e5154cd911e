"""``hexmap.dask.locate`` / ``hexmap.dask.sample``: the Dask entry points, defined in
:mod:`hexmap.query.dask` (optional extra ``hexmap[dask]``; Dask loads on first call)."""

from hexmap.query.dask import locate, sample

__all__ = ["locate", "sample"]
