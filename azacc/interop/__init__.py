"""Bridges to other libraries' types; each submodule needs its library (`azacc.interop.stonesoup`:
Stone Soup, `pip install 'azacc[stonesoup]'`)."""
