"""Acoustic images (docs/method.md §3): conventional frequency-domain beamforming.

``contract`` holds the parameter checks and the geometry both ``Beamformer`` twins derive from; the
Taichi kernel (``beamform``) and its NumPy twin (``reference``) import it and never each other.
"""
