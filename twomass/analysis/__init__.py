"""What runs and designs show: per-run measures and box-and-whisker statistics (paper §III),
robustness curves in k and friction, and every figure (:mod:`twomass.analysis.plots`)."""
