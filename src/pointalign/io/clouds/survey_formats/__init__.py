"""Readers of the survey formats: LAS/LAZ/COPC (through laspy) and E57 (through pye57), their header guards and their
coordinate reference systems."""
