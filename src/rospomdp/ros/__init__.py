"""rospomdp.ros."""
