"""Fault injection for ``daiss-fault-eval``: one module per fault class, each wrapping one
real object of the running system (never editing it) and measuring the hold that follows
(`outcome`)."""
