"""Type aliases shared across azacc (one place, as in diffrax)."""

from typing import Union

import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

__all__ = ["Array", "ArrayLike", "Float", "Int", "RealScalarLike", "Points"]

RealScalarLike = Union[float, int, np.floating, np.integer, Array]
# Points on the tangent plane: any leading batch shape, last axis (x east, y north) in km.
Points = Float[ArrayLike, "*batch 2"]
