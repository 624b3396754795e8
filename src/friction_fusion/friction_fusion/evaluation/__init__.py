"""Evaluation of a run against ground truth and its figures: ``evaluate``, ``plot``."""
