"""Estimation in the presence of outliers: RANSAC, Baarda's data snooping, the correspondence graph."""
