"""Navigators scored by rolling them out (torch): `crossmap eval`, the scorers, the robustness table.

Apart from the rest of eval/, which stays torch-free (metrics on trajectories and texts).
"""
