"""Readers and writers at the library's edge: other formats and libraries (xarray, NetCDF-CF;
ASTERIX recordings, `azacc.io.asterix`)."""
