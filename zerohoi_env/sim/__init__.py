"""MuJoCo simulation of a task: model construction, reference preprocessing, contact readout."""
