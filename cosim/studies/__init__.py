"""Studies on the closed loop: the paper's reproduction, the readings study, interoperability checks,
sweeps on Dask and the benchmark."""
