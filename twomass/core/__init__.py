"""The base layer: the exception hierarchy, input limits checked before work, BLAS thread
discipline, progress bars, the pulse structure of a profile and lazily loaded package names. Imports nothing of twomass."""
