"""rospomdp.belief."""
