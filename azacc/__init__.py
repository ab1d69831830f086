"""azacc: a differentiable JAX model of the accuracy of radar azimuth-bias estimation.

After D. A. Bedin, "Analysis of the estimation accuracy of azimuth systematic errors for a system
of radars". See the README for units and conventions.

The public names are loaded on first use (PEP 562 module `__getattr__`): `import azacc` is
cheap, and a command that maps J never imports the optimisers or the estimators.
"""

import importlib
import importlib.metadata
from typing import TYPE_CHECKING

# public name -> the module that defines it
_EXPORTS = {
    "background": "._criteria",
    "background_k": "._criteria",
    "bias_covariance": "._information",
    "bias_information": "._information",
    "pooled_covariance": "._information",
    "Reference": "._sensors",
    "Reports": "._reports",
    "Registration": "._requests",
    "Criterion": "._requests",
    "bias_covariance_scans": "._schedule",
    "bias_covariance_schedule": "._schedule",
    "BiasEstimate": "._estimate",
    "estimate_biases": "._estimate",
    "estimate_segment": "._segment",
    "evaluate_grid": "._grid",
    "from_rad": "._units",
    "GridMap": "._grid",
    "ground_range": "._earth",
    "horizon_range": "._covariance",
    "identifiability": "._identifiability",
    "Identifiability": "._identifiability",
    "BiasKind": "._biases",
    "Corrections": "._corrections",
    "KINDS": "._biases",
    "J": "._criteria",
    "J_k": "._criteria",
    "load_scenario": "._scenario",
    "optimise_sites": "._design",
    "optimise_zone": "._design",
    "PlotFileError": "._plots",
    "Plots": "._plots",
    "read_plots": ".io.plotfiles",
    "ChunkReport": "._estimate",
    "ReferenceFit": "._estimate",
    "monitor": "._monitor",
    "Monitoring": "._monitor",
    "TimeSlice": "._monitor",
    "PlotFile": ".io.plotfiles",
    "plot_files": ".io.plotfiles",
    "region_objective": "._objectives",
    "Scans": "._sensors",
    "ScenarioError": "._scenario",
    "scenarios": ".scenarios",
    "Scene": "._scene",
    "PlausibilityWarning": "._scene",
    "Scenario": "._scenario",
    "read_scenario": "._scenario",
    "TangentPlane": "._geodesy",
    "RadarSites": "._geodesy",
    "SegmentEstimate": "._segment",
    "Sensitivities": "._sensitivity",
    "sensitivities": "._sensitivity",
    "Sensors": "._sensors",
    "simulate": "._simulate",
    "simulate_reports": "._simulate",
    "site_landscape": "._design",
    "landscape_axes": "._design",
    "SitesResult": "._design",
    "slant_range": "._earth",
    "stack_scenes": "._sweep",
    "stream_grid": "._store",
    "StreamedGrid": "._store",
    "Sweep": "._sweep",
    "sweep": "._sweep",
    "to_rad": "._units",
    "Track": "._tracks",
    "Truth": "._simulate",
    "validate": "._validate",
    "Validation": "._validate",
    "ZoneResult": "._design",
    "optimise_zones": "._campaign",
    "ZonesResult": "._campaign",
    "plan_flight": "._flight",
    "FlightPlan": "._flight",
    "leg_information": "._routes",
    "path_information": "._routes",
    "scan_rates": "._routes",
    "traffic_information": "._traffic",
    "TrafficInformation": "._traffic",
    "time_to_target": "._traffic",
    "TrafficForecast": "._traffic",
    "routes_from_plots": "._traffic",
    "write_scenario": "._scenario",
}

__all__ = sorted(_EXPORTS)
__version__ = importlib.metadata.version("azacc")


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'azacc' has no attribute {name!r}")
    loaded = importlib.import_module(module, __name__)
    value = loaded if module == "." + name else getattr(loaded, name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))


if TYPE_CHECKING:
    from . import scenarios as scenarios
    from ._biases import KINDS as KINDS
    from ._biases import BiasKind as BiasKind
    from ._campaign import ZonesResult as ZonesResult
    from ._campaign import optimise_zones as optimise_zones
    from ._corrections import Corrections as Corrections
    from ._covariance import horizon_range as horizon_range
    from ._criteria import J as J
    from ._criteria import J_k as J_k
    from ._criteria import background as background
    from ._criteria import background_k as background_k
    from ._design import SitesResult as SitesResult
    from ._design import ZoneResult as ZoneResult
    from ._design import landscape_axes as landscape_axes
    from ._design import optimise_sites as optimise_sites
    from ._design import optimise_zone as optimise_zone
    from ._design import site_landscape as site_landscape
    from ._earth import ground_range as ground_range
    from ._earth import slant_range as slant_range
    from ._estimate import BiasEstimate as BiasEstimate
    from ._estimate import ChunkReport as ChunkReport
    from ._estimate import ReferenceFit as ReferenceFit
    from ._estimate import estimate_biases as estimate_biases
    from ._flight import FlightPlan as FlightPlan
    from ._flight import plan_flight as plan_flight
    from ._geodesy import RadarSites as RadarSites
    from ._geodesy import TangentPlane as TangentPlane
    from ._grid import GridMap as GridMap
    from ._grid import evaluate_grid as evaluate_grid
    from ._identifiability import Identifiability as Identifiability
    from ._identifiability import identifiability as identifiability
    from ._information import bias_covariance as bias_covariance
    from ._information import bias_information as bias_information
    from ._information import pooled_covariance as pooled_covariance
    from ._monitor import Monitoring as Monitoring
    from ._monitor import TimeSlice as TimeSlice
    from ._monitor import monitor as monitor
    from ._objectives import region_objective as region_objective
    from ._plots import PlotFileError as PlotFileError
    from ._plots import Plots as Plots
    from ._reports import Reports as Reports
    from ._requests import Criterion as Criterion
    from ._requests import Registration as Registration
    from ._routes import leg_information as leg_information
    from ._routes import path_information as path_information
    from ._routes import scan_rates as scan_rates
    from ._scenario import Scenario as Scenario
    from ._scenario import ScenarioError as ScenarioError
    from ._scenario import load_scenario as load_scenario
    from ._scenario import read_scenario as read_scenario
    from ._scenario import write_scenario as write_scenario
    from ._scene import PlausibilityWarning as PlausibilityWarning
    from ._scene import Scene as Scene
    from ._schedule import bias_covariance_scans as bias_covariance_scans
    from ._schedule import bias_covariance_schedule as bias_covariance_schedule
    from ._segment import SegmentEstimate as SegmentEstimate
    from ._segment import estimate_segment as estimate_segment
    from ._sensitivity import Sensitivities as Sensitivities
    from ._sensitivity import sensitivities as sensitivities
    from ._sensors import Reference as Reference
    from ._sensors import Scans as Scans
    from ._sensors import Sensors as Sensors
    from ._simulate import Truth as Truth
    from ._simulate import simulate as simulate
    from ._simulate import simulate_reports as simulate_reports
    from ._store import StreamedGrid as StreamedGrid
    from ._store import stream_grid as stream_grid
    from ._sweep import Sweep as Sweep
    from ._sweep import stack_scenes as stack_scenes
    from ._sweep import sweep as sweep
    from ._tracks import Track as Track
    from ._traffic import TrafficForecast as TrafficForecast
    from ._traffic import TrafficInformation as TrafficInformation
    from ._traffic import routes_from_plots as routes_from_plots
    from ._traffic import time_to_target as time_to_target
    from ._traffic import traffic_information as traffic_information
    from ._units import from_rad as from_rad
    from ._units import to_rad as to_rad
    from ._validate import Validation as Validation
    from ._validate import validate as validate
    from .io.plotfiles import PlotFile as PlotFile
    from .io.plotfiles import plot_files as plot_files
    from .io.plotfiles import read_plots as read_plots
