"""rospomdp.io.rddl."""
