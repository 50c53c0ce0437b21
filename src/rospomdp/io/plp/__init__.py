"""rospomdp.io.plp."""
