"""Headless simulation: `simulate` and `simulate_preset` over the kernels' integrators."""
