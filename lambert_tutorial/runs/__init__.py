"""Training runs as the project keeps them: the run directory and its files, training one run (Algorithm 1 end to
end, with resume), sweeps of many runs on one machine or a Ray cluster, and the tuning protocol."""
