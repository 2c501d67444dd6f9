"""The pure core: values, frames, trajectories, the mission and its failsafes, control. Imports only
numpy, osqp and the standard library (tests/unit/test_purity.py)."""
