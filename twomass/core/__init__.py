"""The base layer: the exception hierarchy, input limits checked before work, BLAS thread
discipline, progress bars and the pulse structure of a profile. Imports nothing of twomass."""
