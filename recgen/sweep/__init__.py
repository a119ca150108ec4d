"""Time-domain Monte Carlo with the compiled C in the loop (``recgen sweep``).

Layout, in the order a sweep goes through it:

* :mod:`~recgen.sweep.draws`: which quantities are uncertain and each draw's
  values, from ``numpy.random.SeedSequence(seed).spawn`` (draw i is the
  same whatever the number of draws, workers or their order);
* :mod:`~recgen.sweep.engine`: one draw on the perturbed plant, every
  compensation, with the nominal design's compiled filters (compiled once per
  process, keyed by the drive's identity); a diverged run is "unstable";
* :mod:`~recgen.sweep.cluster`: the draws on dask.distributed (a LocalCluster
  of worker processes, or an existing scheduler), or serially in-process;
  results journalled as they come in, so ``--resume`` goes on;
* :mod:`~recgen.sweep.summary`: the per-draw table (CSV, Parquet), quantiles
  and the exceedance probability of the torque rating with its exact 95 %
  interval, and the plots.
"""
