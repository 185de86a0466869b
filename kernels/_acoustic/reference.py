"""NumPy reference twin of the conventional (delay-and-sum) frequency-domain beamformer.

It defines what :mod:`.beamform` computes (docs/method.md §3), with the conventions listed in
:mod:`.contract` (Acoular's), in float64: every bin's steering vectors and block powers, one bin
after the other.
"""

from __future__ import annotations

import numpy as np

from .contract import STEER_TYPES, WINDOWS, BeamformerBase, power_to_db

__all__ = ["Beamformer", "beamform", "STEER_TYPES", "WINDOWS", "power_to_db"]


class Beamformer(BeamformerBase):
    """Conventional frequency-domain beamformer: microphone signals to one power map per frame.

    Parameters are those of :class:`.contract.BeamformerBase` (Acoular's names and defaults).
    """

    def _power(self, spec):
        """``(T, B, F, M)`` spectra -> ``(T, G)`` float64 band power (the reference computation)."""
        t = spec.shape[0]
        out = np.zeros((t, self.rm.shape[0]))
        amp2 = self.amp ** 2
        for fi, k in enumerate(self.wavenumbers()):
            steer = self.amp * np.exp(1j * k * self.rm)  # (G, M): conj of Acoular's h, times sqrt(c_g)
            x = spec[:, :, fi, :]  # (T, B, M)
            s = np.einsum("tbm,gm->tbg", x, steer)
            p = (s.real ** 2 + s.imag ** 2).sum(1)  # (T, G)
            if self.r_diag:
                p -= np.einsum("tbm,gm->tg", x.real ** 2 + x.imag ** 2, amp2)
            p *= self.scale * self.norm
            if self.r_diag:
                np.maximum(p, 0.0, out=p)
            out += p
        return out

    def process(self, signals):
        """Power maps of every whole frame in ``signals``.

        Parameters
        ----------
        signals : ndarray, shape (N, M)
            ``N`` samples of ``M`` microphones; samples past the last whole frame are ignored.

        Returns
        -------
        ndarray, shape (T, *grid_shape), float32
            ``T = N // frame_size`` maps of squared sound pressure (or dB with ``db=True``).
        """
        p = self._power(self.spectra(signals))
        maps = p.astype(np.float32).reshape((p.shape[0], *self.grid_shape))
        return power_to_db(maps) if self.db else maps

    __call__ = process


def beamform(signals, mic_pos, grid_pos, sample_rate, frame_size, **options):
    """One power map per frame: ``Beamformer(mic_pos, grid_pos, sample_rate, frame_size, **options)(signals)``.

    Returns
    -------
    ndarray, shape (T, *grid_shape), float32
    """
    return Beamformer(mic_pos, grid_pos, sample_rate, frame_size, **options).process(signals)
