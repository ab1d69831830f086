"""The model: the question asked (bias kinds, reference, schedule, coverage, criterion) and its answer (information, covariance, criteria, identifiability)."""
