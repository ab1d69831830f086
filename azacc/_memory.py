"""Knowing a request's memory before allocating it: refuse with one sentence instead of crashing."""

import os


def available_bytes() -> int:
    """Memory this process may still take: MemAvailable on Linux, else the physical memory."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 1 << 62


def human(nbytes: float) -> str:
    """A byte count as people write it: 1.7 TiB, 350 MiB."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if nbytes < 1024 or unit == "PiB":
            return f"{nbytes:.3g} {unit}"
        nbytes /= 1024
    return f"{nbytes:.3g} PiB"


def check_memory(nbytes: float, what: str, fix: str, fraction: float = 0.8) -> None:
    """A `ValueError` when `what` needs more than `fraction` of the memory available.

    The message says how big, how much there is, and `fix` (what to change)."""
    free = available_bytes()
    if nbytes > fraction * free:
        raise ValueError(
            f"{what} needs {human(nbytes)}, more than the {human(free)} of memory available; {fix}"
        )
