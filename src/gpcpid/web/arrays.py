"""The API's arrays on the wire: little-endian float32, base64."""

from __future__ import annotations

import base64

import numpy as np

__all__ = ["decode_array", "encode_array"]


def encode_array(a: np.ndarray) -> str:
    """Little-endian float32, base64 (NaN and inf survive; see :func:`decode_array`)."""
    return base64.b64encode(np.ascontiguousarray(a, dtype="<f4").tobytes()).decode("ascii")


def decode_array(s: str) -> np.ndarray:
    """Inverse of the arrays in the API's answers (base64 of little-endian float32)."""
    return np.frombuffer(base64.b64decode(s), dtype="<f4").astype(float)
