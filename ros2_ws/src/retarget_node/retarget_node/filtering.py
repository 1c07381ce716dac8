"""Small signal tools: Savitzky-Golay smoothing (numpy only), stance-mask cleaning, smooth blends."""
from __future__ import annotations

import numpy as np


def _sg_matrix(window: int, order: int) -> np.ndarray:
    """(window, window) matrix M: row k gives the weights of the polynomial fit evaluated at position k."""
    k = np.arange(window, dtype=np.float64)
    A = np.vander(k - (window - 1) / 2.0, order + 1, increasing=True)  # (w, order+1)
    return A @ np.linalg.pinv(A)  # hat matrix


def savgol(x: np.ndarray, window: int = 9, order: int = 3) -> np.ndarray:
    """Savitzky-Golay smoothing along axis 0; the edges use the fit of the first/last window (scipy 'interp')."""
    x = np.asarray(x, dtype=np.float64)
    T = x.shape[0]
    if window % 2 == 0:
        window += 1
    if T < window:
        window = T if T % 2 == 1 else T - 1
    if window <= order + 1 or window < 3:
        return x.copy()
    flat = x.reshape(T, -1)
    M = _sg_matrix(window, order)
    h = window // 2
    c = M[h]
    out = np.empty_like(flat)
    win = np.lib.stride_tricks.sliding_window_view(flat, window, axis=0)  # (T-w+1, D, w)
    out[h:T - h] = win @ c
    out[:h] = M[:h] @ flat[:window]
    out[T - h:] = M[h + 1:] @ flat[T - window:]
    return out.reshape(x.shape)


def segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (start, end) runs of True."""
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return []
    d = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


def clean_mask(mask: np.ndarray, max_gap: int = 2, min_len: int = 3) -> np.ndarray:
    """Close False gaps of <= max_gap frames between True runs, then drop True runs shorter than min_len."""
    m = np.asarray(mask, dtype=bool).copy()
    segs = segments(m)
    for (a0, b0), (a1, _) in zip(segs[:-1], segs[1:]):
        if a1 - b0 - 1 <= max_gap:
            m[b0 + 1:a1] = True
    for a, b in segments(m):
        if b - a + 1 < min_len:
            m[a:b + 1] = False
    return m
