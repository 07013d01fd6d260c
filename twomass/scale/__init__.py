"""Many designs and plants at once on Dask: design maps over a grid, Monte Carlo over spreads."""
