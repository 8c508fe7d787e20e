"""Observation, reward and termination terms of the GAMMA task (pure torch functions, registered by name)."""
