"""What is computed about a model or a run: the frequency domain, the exact track, spectra, the
time step's resolution, plausibility, convergence and the rail's section forces."""
