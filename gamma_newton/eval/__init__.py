"""Evaluation: fixed episode sets, metrics, scripted policies."""
