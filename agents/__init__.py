"""Training, evaluation, plots and the ``ramp-env`` command line."""
