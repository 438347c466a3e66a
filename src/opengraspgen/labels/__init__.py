"""Labels from physics: the antipodal (and suction) candidate sampler, the poses-to-labels path,
the `label` and `kappa` stages, the labels' noise floors, and the checks against reference labels."""
