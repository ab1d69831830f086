"""Estimation: plots and reference reports, the simulator, the estimators, corrections and monitoring."""
