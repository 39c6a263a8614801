"""The evaluation stage (no JAX): the DriveMRP metric, reports, plots and baselines."""
