"""Perception: RoI extraction, grasp predictors, ground-truth grasps."""
