"""Where the chunks of a reduction live: in this process, spilled to disk, or on a Dask cluster.

An estimate over a recording too big for memory is a reduction: every chunk (a file, or a time
slice) holds its own state — its plots, its legs, its pending step — and each pass applies one
function to every chunk's state, `fn(state, *args) -> (new state, small result)`, and brings the
small results back to be added up. A `Chunks` holder decides only where the states live between
passes; what a pass computes is the estimator's (`azacc._estimation.estimate`).

- `InMemory`: the states stay in this process (one recording that fits).
- `Spilled`: each state is written to a temporary directory between passes, so that memory holds
  one chunk at a time however long the archive.
- `OnDask`: the states stay in the memory of a `dask.distributed` cluster's workers (the extra
  `azacc[distributed]`); passes run there in parallel and only the small results travel.
"""

import os
import pickle
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path


class InMemory:
    """The chunks' states in this process."""

    def __init__(self) -> None:
        self._states: list = []

    def __len__(self) -> int:
        return len(self._states)

    def start(self, fn: Callable, sources: Iterable, *args) -> list:
        """Build every chunk's state from its source, `fn(source, *args) -> (state, result)`; the
        results, in the sources' order."""
        results = []
        for source in sources:
            state, result = fn(source, *args)
            self._keep(len(results), state)
            results.append(result)
        return results

    def map(self, fn: Callable, *args) -> list:
        """One pass: `fn(state, *args) -> (state, result)` on every chunk; the results in order."""
        results = []
        for i in range(len(self)):
            state, result = fn(self._load(i), *args)
            self._keep(i, state)
            results.append(result)
        return results

    def close(self) -> None:
        self._states = []

    def _keep(self, i: int, state) -> None:
        if i == len(self._states):
            self._states.append(state)
        else:
            self._states[i] = state

    def _load(self, i: int):
        return self._states[i]

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Spilled(InMemory):
    """The chunks' states on disk between passes (a temporary directory, removed on `close`):
    memory holds one chunk at a time. `directory`: where to make it (default: the system's)."""

    def __init__(self, directory: str | os.PathLike | None = None) -> None:
        super().__init__()
        self._dir = tempfile.TemporaryDirectory(prefix="azacc-chunks-", dir=directory)

    def _keep(self, i: int, state) -> None:
        path = Path(self._dir.name) / f"{i:06d}.pickle"
        with path.open("wb") as f:
            pickle.dump(state, f, protocol=pickle.HIGHEST_PROTOCOL)
        super()._keep(i, path)

    def _load(self, i: int):
        with self._states[i].open("rb") as f:
            return pickle.load(f)

    def close(self) -> None:
        super().close()
        self._dir.cleanup()


def _state(pair):
    return pair[0]


def _result(pair):
    return pair[1]


def _call(state, fn, args):
    return fn(state, *args)


class OnDask:
    """The chunks' states in a `dask.distributed` cluster's memory: each pass runs on the workers,
    one task per chunk, and gathers only the results. `client`: a `distributed.Client`."""

    def __init__(self, client) -> None:
        self._client = client
        self._states: list = []

    def __len__(self) -> int:
        return len(self._states)

    def _run(self, inputs: Sequence, fn: Callable, args) -> list:
        # The arguments travel once per pass (a scene, the biases), not once per chunk; under keys of
        # their own (hash=False), since a pass's key released as the next scatters it would lose it.
        shared = self._client.scatter(list(args), broadcast=True, hash=False) if args else []
        pairs = self._client.map(_call, list(inputs), fn=fn, args=shared, pure=False)
        self._states = self._client.map(_state, pairs, pure=False)
        results = self._client.gather(self._client.map(_result, pairs, pure=False))
        del pairs
        return results

    def start(self, fn: Callable, sources: Iterable, *args) -> list:
        return self._run(list(sources), fn, args)

    def map(self, fn: Callable, *args) -> list:
        return self._run(self._states, fn, args)

    def close(self) -> None:
        self._states = []

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def holder_for(n_chunks: int, client=None, spill=None):
    """Where `n_chunks` chunks live: on `client`'s cluster when one is given, spilled to disk when
    `spill` (True, or the directory to spill into; default: when there are several), else in
    memory."""
    if client is not None:
        if spill:
            raise ValueError(
                "spill is for chunks held in this process; a Dask cluster's workers spill by their own memory limits"
            )
        return OnDask(client)
    if spill is None:
        spill = n_chunks > 1
    if spill is False:
        return InMemory()
    return Spilled(None if spill is True else spill)
