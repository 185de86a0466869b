"""Constant-velocity motion model of a tracked box's top-left corner (the adaptive fusion rule's prior).

State ``(x, y, vx, vy)`` in pixels and pixels per frame; a discrete white-acceleration Kalman
filter with a velocity that decays while no measurement arrives (a target that stops being seen
is assumed to slow down rather than fly on in a straight line). The filter predicts where the
target is, tells how far a measurement lies from that prediction in units of the combined
uncertainty (the squared Mahalanobis distance of the innovation), and takes a fused measurement
with its variance.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ConstantVelocity", "chi2_gate"]


def chi2_gate(probability):
    """Squared Mahalanobis radius that holds ``probability`` of 2-D Gaussian innovations.

    For two degrees of freedom the chi-square quantile has the closed form ``-2 ln(1 - p)``
    (0.99 -> 9.21).
    """
    p = float(probability)
    if not 0.0 < p < 1.0:
        raise ValueError(f"gate probability must be in (0, 1); got {probability!r}")
    return -2.0 * math.log(1.0 - p)


#: White acceleration over one frame, ``G = (1/2, 1)^T (1/2, 1)`` per axis, state ``(x, y, vx, vy)``.
_G = np.array([[0.25, 0, 0.5, 0], [0, 0.25, 0, 0.5], [0.5, 0, 1, 0], [0, 0.5, 0, 1]], np.float64)


def _transition(a):
    """State transition over one frame with the velocity scaled by ``a``."""
    return np.array([[1, 0, 1, 0], [0, 1, 0, 1], [0, 0, a, 0], [0, 0, 0, a]], np.float64)


def _inverse2(cov, variance):
    """``(cov[:2, :2] + variance * I)^-1`` in closed form (the 2 x 2 innovation covariance; a
    LAPACK call costs more than the arithmetic here, and the tracker calls this several times a frame)."""
    a, b = cov[0, 0] + variance, cov[0, 1]
    c, d = cov[1, 0], cov[1, 1] + variance
    det = a * d - b * c
    return np.array([[d, -b], [-c, a]]) / det


class ConstantVelocity:
    """Kalman filter of a point moving with a nearly constant velocity.

    Parameters
    ----------
    x, y : float
        Initial position (pixels); the initial velocity is 0.
    acceleration : float
        Standard deviation of the target's acceleration, pixels per frame^2 (the process noise:
        how much the velocity may change from one frame to the next).
    velocity_decay : float in (0, 1]
        Factor applied to the velocity at every prediction made without a measurement since the
        previous one (``exp(-1 / (fps * memory))`` for a velocity memory in seconds).
    velocity_std : float
        Initial velocity uncertainty (pixels per frame).
    position_std : float
        Initial position uncertainty (pixels).
    max_std : float
        Cap on the position uncertainty (pixels): a track lost for long is "anywhere in the frame",
        no more.
    """

    def __init__(self, x, y, *, acceleration, velocity_std, velocity_decay=1.0, position_std=1.0, max_std=1e4):
        self.state = np.array([float(x), float(y), 0.0, 0.0])
        self.v0 = float(velocity_std)
        self.cov = np.diag([position_std ** 2, position_std ** 2, self.v0 ** 2, self.v0 ** 2])
        self.q = float(acceleration) ** 2
        self.decay = float(velocity_decay)
        self.max_var = float(max_std) ** 2
        self._measured = True
        self._F = {True: _transition(1.0), False: _transition(self.decay)}  # after a measurement / not

    @property
    def position(self):
        return self.state[:2].copy()

    @property
    def position_cov(self):
        return self.cov[:2, :2].copy()

    def predict(self):
        """Advance one frame; returns the predicted position ``(2,)``."""
        F = self._F[self._measured]  # the velocity decays only while no measurement arrives
        self.state = F @ self.state
        self.cov = F @ self.cov @ F.T + self.q * _G
        for i in (0, 1):
            if self.cov[i, i] > self.max_var:
                s = math.sqrt(self.max_var / self.cov[i, i])
                self.cov[i, :] *= s
                self.cov[:, i] *= s
        self._measured = False
        return self.position

    def mahalanobis2(self, points, variance):
        """Squared Mahalanobis distances ``(K,)`` of measurements ``(K, 2)`` with isotropic
        measurement ``variance`` (pixels^2) from the current prediction."""
        d = np.atleast_2d(np.asarray(points, np.float64)) - self.state[:2]
        return np.einsum("ki,ij,kj->k", d, _inverse2(self.cov, float(variance)), d)

    def update(self, z, variance):
        """Take a measured position ``z`` ``(2,)`` with isotropic ``variance`` (pixels^2)."""
        K = self.cov[:, :2] @ _inverse2(self.cov, float(variance))
        self.state = self.state + K @ (np.asarray(z, np.float64) - self.state[:2])
        self.cov = (np.eye(4) - K @ np.eye(2, 4)) @ self.cov
        self._measured = True
        return self.position

    def reset(self, x, y, position_std):
        """Re-seed the position (velocity 0), e.g. when the track is re-acquired far from its prediction;
        returns it."""
        self.state = np.array([float(x), float(y), 0.0, 0.0])
        self.cov = np.diag([position_std ** 2, position_std ** 2, self.v0 ** 2, self.v0 ** 2])
        self._measured = True
        return self.position
