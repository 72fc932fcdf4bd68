"""Studies of the runtime: integrators, the wall map, stability boundaries, model reduction, sweeps."""
