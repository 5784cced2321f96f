"""ramp-env's applications: training, evaluation, the benchmark's protocol (:mod:`agents.protocol`),
the regime map, sweeps, figures, the ramp-env CLI."""

import os

# The planners (oracle, mpc) run many small eigendecompositions; a multi-threaded BLAS makes them
# about twice as slow on 2 cores. Only a default: an explicit setting wins, and it has no effect
# when numpy was imported before this package.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
