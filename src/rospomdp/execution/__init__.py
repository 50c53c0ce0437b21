"""rospomdp.execution."""
