"""Padded sizes: arrays whose lengths vary from call to call (a recording's plots, a simulation's
detections) are padded to a bucket size, so that calls of similar sizes share one compiled
program instead of compiling one per length."""

MIN_BUCKET = 64


def bucket(n: int) -> int:
    """The padded size for n: the least k·2^e ≥ n with 4 ≤ k ≤ 8, at least `MIN_BUCKET` — at
    most a quarter wasted, and few distinct shapes."""
    if n <= MIN_BUCKET:
        return MIN_BUCKET
    e = n.bit_length() - 3
    return -(-n // (1 << e)) << e
