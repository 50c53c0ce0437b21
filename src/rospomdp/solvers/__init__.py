"""rospomdp.solvers."""
