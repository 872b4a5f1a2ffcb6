"""Planarization: the closest mesh with planar faces (Poranne et al. 2013) and its convexity."""

from .stage import DEFAULT_TOL, FaceConvexity, Planarized, face_convexity, local_global, planarize

__all__ = ["DEFAULT_TOL", "FaceConvexity", "Planarized", "face_convexity", "local_global", "planarize"]
