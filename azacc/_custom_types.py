"""Type aliases shared across azacc (one place, as in diffrax)."""

from jaxtyping import Array, ArrayLike, Float, Int

__all__ = ["Array", "ArrayLike", "Float", "Int"]
