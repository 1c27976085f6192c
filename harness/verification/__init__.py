"""Verification: the native solvers against the established codes, statistically
(statcompare: batch-means comparison of native and LAMMPS grain statistics on a frozen
wind; batchmeans: the standard errors it uses). Above the backends and the coupler in
the layers; scripts/ and `sandflow crosscheck` are its entry points."""
