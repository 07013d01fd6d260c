"""The plant (paper §II, DESIGN.md §1): validated parameters and their state space, the exact
stick–slip simulation of a profile (whole or one step at a time) and virtual experiments."""
