"""Helpers shared by the experiment scripts.

argparse types, so that a bad value is argparse's one-line usage error
(exit status 2), not a traceback from deep inside a run; and strict JSON.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np


def positive_int(text: str) -> int:
    """An int >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not an integer"
        ) from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be >= 1")
    return value


def existing_file(text: str) -> str:
    """The path of a file that exists."""
    if not Path(text).is_file():
        raise argparse.ArgumentTypeError(f"{text}: no such file")
    return text


def jsonable(x):
    """`x` with numpy values as Python ones and non-finite floats as None,
    for `json.dumps(..., allow_nan=False)`."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        return jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
