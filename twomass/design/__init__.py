"""Input design (paper §II-A, §II-B): the LP of one horizon, the minimum-time search, minimax
over ranges, continuous refinement of the switch times, the reversal MILP and what a design is for."""
