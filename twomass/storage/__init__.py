"""Run sets on disk: one CSV and one JSON per run, written as recorded, never overwritten.
Imports only :mod:`twomass.core`."""
