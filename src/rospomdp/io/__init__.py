"""rospomdp.io."""
