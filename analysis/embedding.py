"""Delay embedding of a scalar time series (Takens 1981), shared by the estimators that work on a
reconstructed state space (:mod:`analysis.wolf`, :mod:`analysis.surrogates`).

Delays are whole samples: the embedding is an indexing operation on the sampled series, so a delay
in seconds would only be rounded here; the caller converts, with its own sampling interval.
"""

from __future__ import annotations

import numpy as np

__all__ = ["delay_embed"]


def delay_embed(s: np.ndarray, dim: int, tau_samples: int) -> np.ndarray:
    """Rows ``Y[i] = (s[i], s[i + tau], ..., s[i + (dim-1)*tau])`` for ``i = 0 .. N-1-(dim-1)*tau``;
    shape (N - (dim-1)*tau_samples, dim). The arguments are the caller's, already checked."""
    m = s.size - (dim - 1) * tau_samples
    idx = np.arange(m)[:, None] + tau_samples * np.arange(dim)[None, :]
    return s[idx]
