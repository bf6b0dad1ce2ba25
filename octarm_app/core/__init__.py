"""The model's data and physics above the kernels: parameters, schedules, controllers as data,
presets, trajectories, the checked model functions and the model checks (no I/O)."""
