"""Evaluation: the cell protocol (11-point AP), typed metrics, ground truth, report tables."""
