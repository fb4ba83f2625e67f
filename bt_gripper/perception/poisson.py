"""Height from its gradient: the least-squares (Poisson) solve with a DCT, Neumann boundary.

The Laplacian with reflecting (Neumann) boundaries is diagonal in the DCT-II basis, so the
height whose gradient best fits ``(gx, gy)`` in the least-squares sense is one forward DCT of
the gradient's divergence, a division by the Laplacian's eigenvalues and one inverse DCT
(scipy.fft). The mean height is undetermined and returned as zero.
"""

from __future__ import annotations

import numpy as np


def poisson_denominator(shape: tuple[int, int]) -> np.ndarray:
    """Eigenvalues of the Neumann Laplacian in the DCT-II basis (the (0, 0) term set to 1)."""
    h, w = shape
    ky = 2.0 * (np.cos(np.pi * np.arange(h) / h) - 1.0)
    kx = 2.0 * (np.cos(np.pi * np.arange(w) / w) - 1.0)
    denominator = ky[:, None] + kx[None, :]
    denominator[0, 0] = 1.0
    return denominator.astype(np.float32)


def integrate(gx: np.ndarray, gy: np.ndarray, denominator: np.ndarray) -> np.ndarray:
    """Least-squares height (float32, mean zero) from forward-difference slopes ``gx, gy``.

    ``gx[y, x]`` is the height change from column x-1 to x (likewise ``gy`` along rows), in
    height units per pixel; ``denominator`` comes from :func:`poisson_denominator`.
    """
    import scipy.fft  # here: SciPy's FFT takes 35 ms to import, and only the depth method needs it

    divergence = np.zeros(gx.shape, np.float32)
    divergence[:, 1:] += gx[:, 1:] - gx[:, :-1]
    divergence[1:, :] += gy[1:, :] - gy[:-1, :]
    spectrum = scipy.fft.dctn(divergence, norm="ortho", workers=1) / denominator
    spectrum[0, 0] = 0.0
    return scipy.fft.idctn(spectrum, norm="ortho", workers=1).astype(np.float32)
