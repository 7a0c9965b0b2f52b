"""A thruster (actuator) FMU in C: first-order lag, rate limit and a dead-band with state events."""
