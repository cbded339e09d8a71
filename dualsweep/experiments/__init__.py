"""Experiments that reproduce and extend the paper's evaluation (Table I, Fig. 7); pure functions of a
config and a seed, so they run the same on one core, on many, or on a cluster."""
