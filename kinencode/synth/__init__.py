"""Synthetic studies of reach-to-grasp movements (the embedded default)."""
