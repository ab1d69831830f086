"""Maps: the model evaluated over grids, tile by tile (culling, streaming to a store)."""
