"""Seeded defects that the fast test tier must catch (docs/developing.md).

Each mutation replaces one piece of the library's source, runs the fast tier (`pytest -m "not
slow" -x`), and restores the file; it is caught when the tier fails. The mutations are the defects
the tiers were cut against: before a slow test is cut or shrunk, what it guards must keep one of
these caught (add one here for a new class of defect).

    python tools/mutation_check.py            # all of them
    python tools/mutation_check.py rho-lsb    # one, by name

Prints one line per mutation (caught or MISSED, the first failing test, the time) and exits 1
if any was missed.
"""

import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# name: (file, the exact source text, its defective replacement, what the defect is)
MUTATIONS = {
    "eq8-sign": (
        "azacc/_engine/covariance.py",
        "fl + (kyy * gyy + 2 * kxy * gxy + kxx * gxx) / det",
        "fl + (kyy * gyy - 2 * kxy * gxy + kxx * gxx) / det",
        "a sign in eq. (8)'s quadratic form b_kᵀ K⁻¹ b_k",
    ),
    "range-column": (
        "azacc/_engine/biases.py",
        "def _range_column(r, e1, e2, velocity):\n    return e1",
        "def _range_column(r, e1, e2, velocity):\n    return 0 * e1",
        "the range-offset kind's column dropped",
    ),
    "adjoint-term": (
        "azacc/_engine/covariance.py",
        "(ci * kxx, 2 * ci * kxy, ci * kyy)",
        "(ci * kxx, 0 * ci * kxy, ci * kyy)",
        "one term of the closed form's custom adjoint",
    ),
    "rho-lsb": (
        "azacc/io/asterix.py",
        "rho[unique] / 256 * NM_KM",
        "rho[unique] / 255 * NM_KM",
        "the LSB of ASTERIX I048/040 ρ",
    ),
    "identifiability-threshold": (
        "azacc/_engine/covariance.py",
        "\nSINGULAR_RTOL = 16\n",
        "\nSINGULAR_RTOL = 160\n",
        "the identifiability threshold 10 × too large",
    ),
    "coverage-edge": (
        "azacc/_engine/coverage.py",
        "return (r2 <= hi * hi) & (r2 >= lo * lo)",
        "return (r2 <= (hi + 5.0) ** 2) & (r2 >= lo * lo)",
        "the coverage edge shifted by 5 km",
    ),
}


def run(name: str) -> bool:
    path, old, new, what = MUTATIONS[name]
    file = ROOT / path
    source = file.read_text(encoding="utf-8")
    if source.count(old) != 1:
        raise SystemExit(
            f"{name}: the text to mutate is not found exactly once in {path}; update tools/mutation_check.py"
        )
    start = time.perf_counter()
    try:
        file.write_text(source.replace(old, new), encoding="utf-8")
        test = subprocess.run(
            [
                sys.executable,
                "-m",
                "pytest",
                "-q",
                "-x",
                "-m",
                "not slow",
                "-p",
                "no:cacheprovider",
                "-n",
                "0",
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            env={**os.environ, "AZACC_MUTATION_CHECK": name},  # the source-text test steps aside
        )
    finally:
        file.write_text(source, encoding="utf-8")
    failed = re.findall(r"^FAILED (\S+)", test.stdout, re.M)
    caught = test.returncode != 0
    first = failed[0] if failed else ("(no failing test)" if not caught else f"(exit {test.returncode})")
    print(
        f"{'caught' if caught else 'MISSED':>7}  {name:<26} {time.perf_counter() - start:6.0f} s  {what}: {first}"
    )
    return caught


if __name__ == "__main__":
    names = sys.argv[1:] or list(MUTATIONS)
    unknown = set(names) - set(MUTATIONS)
    if unknown:
        raise SystemExit(f"unknown mutation(s) {sorted(unknown)}; known: {', '.join(MUTATIONS)}")
    results = [run(n) for n in names]
    sys.exit(0 if all(results) else 1)
