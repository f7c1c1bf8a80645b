"""Shadows from visibility: ellipses (thesis 6.3), curvature ellipses (6.4)."""
