"""Pure numpy/numba occupant model: control chain, plant, scenarios and the batch loop."""
