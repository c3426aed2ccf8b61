"""Many runs: sweeps over studies (worker processes or a Dask cluster), the experiment directory,
calibration, R-HGN training from recorded patterns, and the environment generator."""
