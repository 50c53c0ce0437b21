"""rospomdp.compile."""
