"""Sweeps: many runs of one scenario with parameters varied (docs/sweeps.md).

* :mod:`~cobot3d.sweep.spec` — sweep files (grids, seeded ranges, product or Latin
  hypercube);
* :mod:`~cobot3d.sweep.resolve` — a run's overrides (``--set`` keys and ``robot.*``) → a
  validated scenario, and its key (the hash of the resolved scenario);
* :mod:`~cobot3d.sweep.batch` — the batched lockstep engine (the cycle on numpy arrays);
* :mod:`~cobot3d.sweep.engine` — a chunk of runs → table rows (batched or scalar);
* :mod:`~cobot3d.sweep.driver` — the resumable sweep folder, in process or on Dask;
* :mod:`~cobot3d.sweep.report` — sensitivity figures and rankings.

Nothing here is imported by ``import cobot3d``; Dask only inside the driver's functions.
"""

from __future__ import annotations

__all__ = ["load_sweep"]

from cobot3d.sweep.spec import load_sweep
