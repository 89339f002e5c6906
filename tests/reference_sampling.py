"""NumPy reads of an image at arbitrary points, bilinear or Keys's cubic convolution, edges
replicated: vrr.lightfield.resample.sample as first written (whole-array gathers, one pass per
tap), the independent reference of the compiled loops that replaced it."""

import numpy as np


def keys(t):
    """Keys's cubic convolution weights (a = −1/2) of the taps at −1, 0, 1, 2 for t ∈ [0, 1)."""
    t2, t3 = t * t, t * t * t
    return (-0.5 * t3 + t2 - 0.5 * t, 1.5 * t3 - 2.5 * t2 + 1.0, -1.5 * t3 + 2.0 * t2 + 0.5 * t,
            0.5 * t3 - 0.5 * t2)


def numpy_sample(image, columns, rows, *, cubic=False):
    img = np.asarray(image, dtype=np.float32)
    h, w = img.shape[:2]
    if cubic:
        u = np.clip(np.asarray(columns, dtype=np.float32), -1, w)
        v = np.clip(np.asarray(rows, dtype=np.float32), -1, h)
        u0, v0 = np.floor(u), np.floor(v)
        wu = keys((u - u0)[..., None])
        wv = keys((v - v0)[..., None])
        u0, v0 = u0.astype(np.intp), v0.astype(np.intp)
        out = np.zeros(u.shape + img.shape[2:], np.float32)
        for j in range(4):
            vj = np.clip(v0 + j - 1, 0, h - 1)
            line = np.zeros_like(out)
            for i in range(4):
                line += wu[i] * img[vj, np.clip(u0 + i - 1, 0, w - 1)]
            out += wv[j] * line
        return out
    u = np.clip(np.asarray(columns, dtype=np.float32), 0, w - 1)
    v = np.clip(np.asarray(rows, dtype=np.float32), 0, h - 1)
    u0 = np.minimum(np.floor(u).astype(np.intp), max(w - 2, 0))
    v0 = np.minimum(np.floor(v).astype(np.intp), max(h - 2, 0))
    fu = (u - u0)[..., None]
    fv = (v - v0)[..., None]
    u1 = np.minimum(u0 + 1, w - 1)
    v1 = np.minimum(v0 + 1, h - 1)
    top = img[v0, u0] * (1 - fu) + img[v0, u1] * fu
    bottom = img[v1, u0] * (1 - fu) + img[v1, u1] * fu
    return top * (1 - fv) + bottom * fv
