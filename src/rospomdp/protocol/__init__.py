"""rospomdp.protocol."""
