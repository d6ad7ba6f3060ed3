"""The two arithmetics the guidance laws run on: one state as floats, or rows as numpy arrays.

A law written once against a namespace ``xp`` runs on Python floats (``FLOAT``: one state in
microseconds) or on numpy arrays of rows (``ARRAY``) with the same operations, so a row of a
batch equals the same state solved alone bit for bit. For that the float namespace calls
numpy's own kernels for the transcendental functions: the math module's ``exp``, ``acos``,
``cosh``, ``sinh`` (and others) differ from numpy's SIMD kernels in the last bit for some inputs
on AVX-512 CPUs (13 of 16 UPFG cold starts differed). ``sqrt`` is correctly rounded in both, so
the faster ``math.sqrt`` is kept.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import numpy as np


def _where_float(condition: Any, a: Any, b: Any) -> Any:
    return a if condition else b


def _on_float(ufunc: np.ufunc) -> Callable[[float], float]:
    """``ufunc`` applied to one float: numpy's kernel, the one its arrays use."""

    def on_float(x: float) -> float:
        return float(ufunc(x))

    return on_float


FLOAT = SimpleNamespace(
    sqrt=math.sqrt,
    exp=_on_float(np.exp),
    log=_on_float(np.log),
    cos=_on_float(np.cos),
    sin=_on_float(np.sin),
    tan=_on_float(np.tan),
    atan=_on_float(np.arctan),
    acos=_on_float(np.arccos),
    cosh=_on_float(np.cosh),
    sinh=_on_float(np.sinh),
    abs=abs,
    isfinite=math.isfinite,
    minimum=min,
    maximum=max,
    where=_where_float,
    array=False,
)
ARRAY = SimpleNamespace(
    sqrt=np.sqrt,
    exp=np.exp,
    log=np.log,
    cos=np.cos,
    sin=np.sin,
    tan=np.tan,
    atan=np.arctan,
    acos=np.arccos,
    cosh=np.cosh,
    sinh=np.sinh,
    abs=np.abs,
    isfinite=np.isfinite,
    minimum=np.minimum,
    maximum=np.maximum,
    where=np.where,
    array=True,
)
