"""rospomdp.model."""
