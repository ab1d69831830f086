"""A map shared by several processes (hosts) with `jax.distributed`, streamed into one Zarr store.

Every process evaluates every count-th tile of the grid on its own devices (sharded over them by
`jax.sharding`) and writes those tiles into the shared store; process 0 creates the store first.
On a cluster, start one process per host with the coordinator's address (SLURM and Open MPI are
detected by `jax.distributed.initialize()` without arguments). On one machine, try it with two
local processes:

    python examples/multihost_map.py --processes 2 --store /tmp/multihost.zarr

which starts both (process 0 is the coordinator on localhost) and checks the store against a
single-process map. By hand, on each host i of N:

    python examples/multihost_map.py --coordinator HOST0:12355 --num-processes N --process-id i \
        --store /shared/map.zarr
"""

import argparse
import subprocess
import sys
import time

import numpy as np


def work(args) -> None:
    import jax

    jax.config.update("jax_enable_x64", True)
    jax.distributed.initialize(
        coordinator_address=args.coordinator, num_processes=args.num_processes, process_id=args.process_id
    )
    from jax.experimental import multihost_utils

    import azacc

    scene = azacc.scenarios.novosibirsk()
    x, y = np.arange(-100, 300.01, args.step), np.arange(-100, 500.01, args.step)
    me, count = jax.process_index(), jax.process_count()
    if me == 0:  # create the store (its metadata) and no tiles yet
        azacc.stream_grid(scene, x, y, args.store, tile_points=args.tile_points, part=(0, count), create=True)
    multihost_utils.sync_global_devices("store created")
    if me != 0:
        azacc.stream_grid(
            scene, x, y, args.store, tile_points=args.tile_points, part=(me, count), create=False
        )
    multihost_utils.sync_global_devices("tiles written")
    print(f"process {me}/{count}: done ({len(jax.local_devices())} local devices)", flush=True)


def launch(args) -> int:
    """Start `--processes` local processes of this script and check the store they write."""
    port = 12355
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                __file__,
                "--coordinator",
                f"localhost:{port}",
                "--num-processes",
                str(args.processes),
                "--process-id",
                str(i),
                "--store",
                args.store,
                "--step",
                str(args.step),
                "--tile-points",
                str(args.tile_points),
            ]
        )
        for i in range(args.processes)
    ]
    codes = [p.wait(timeout=600) for p in procs]
    if any(codes):
        print(f"a process failed: exit codes {codes}")
        return 1
    import jax

    jax.config.update("jax_enable_x64", True)
    import zarr

    import azacc

    scene = azacc.scenarios.novosibirsk()
    x, y = np.arange(-100, 300.01, args.step), np.arange(-100, 500.01, args.step)
    ref = azacc.evaluate_grid(scene, x, y, per_radar=False).J
    got = zarr.open_group(args.store, mode="r")["J"][:]
    finite = np.isfinite(ref)
    diff = float(np.max(np.abs(got[finite] / ref[finite] - 1)))
    print(
        f"{args.processes} processes wrote {got.size:,} points; max relative difference from one process: {diff:.1e}"
    )
    return 0 if diff < 1e-12 else 1


def missing_zarr() -> str | None:
    """Why the map cannot be written (its store needs zarr), checked before any process starts:
    without it, process 0 fails and the others wait for it until the coordinator times out."""
    try:
        import zarr  # noqa: F401
    except ImportError:
        return "this example writes a Zarr store, which needs zarr: pip install 'azacc[zarr]'"
    return None


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--processes", type=int, help="start this many local processes and check the result")
    p.add_argument("--coordinator", help="HOST:PORT of process 0")
    p.add_argument("--num-processes", type=int)
    p.add_argument("--process-id", type=int)
    p.add_argument("--store", default="multihost_map.zarr")
    p.add_argument("--step", type=float, default=1.0, help="grid step, km")
    p.add_argument("--tile-points", type=int, default=1 << 16)
    args = p.parse_args()
    reason = missing_zarr()
    if reason is not None:
        print(f"{p.prog}: {reason}", file=sys.stderr)
        return 2
    if args.processes:
        start = time.perf_counter()
        code = launch(args)
        print(f"{time.perf_counter() - start:.1f} s")
        return code
    work(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
