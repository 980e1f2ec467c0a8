"""A lower bound on the worst-case L2 gain over admissible delays ``r(t)``, and instability proofs."""
