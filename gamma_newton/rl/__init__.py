"""Reinforcement-learning models and policy export for rsl-rl."""
