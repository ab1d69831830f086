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
    "background": "._engine.criteria",
    "background_k": "._engine.criteria",
    "bias_covariance": "._engine.criteria",
    "bias_information": "._engine.information",
    "pooled_covariance": "._engine.information",
    "Reference": "._engine.sensors",
    "Reports": "._estimation.reports",
    "Registration": "._engine.requests",
    "Criterion": "._engine.criterion",
    "Coverage": "._engine.coverage",
    "Balanced": "._engine.requests",
    "Instants": "._engine.requests",
    "bias_covariance_scans": "._engine.schedule",
    "bias_covariance_schedule": "._engine.schedule",
    "BiasEstimate": "._estimation.estimate",
    "estimate_biases": "._estimation.estimate",
    "estimate_segment": "._estimation.segment",
    "evaluate_grid": "._maps.grid",
    "from_rad": "._units",
    "GridMap": "._maps.grid",
    "ground_range": "._engine.earth",
    "horizon_range": "._engine.coverage",
    "identifiability": "._engine.identifiability",
    "Identifiability": "._engine.identifiability",
    "BiasKind": "._engine.biases",
    "Corrections": "._estimation.corrections",
    "KINDS": "._engine.biases",
    "J": "._engine.criteria",
    "J_k": "._engine.criteria",
    "load_scenario": "._scenario",
    "optimise_sites": "._design.siting",
    "optimise_zone": "._design.siting",
    "PlotFileError": "._estimation.plots",
    "Plots": "._estimation.plots",
    "read_plots": ".io.plotfiles",
    "ChunkReport": "._estimation.estimate",
    "ReferenceFit": "._estimation.estimate",
    "monitor": "._estimation.monitor",
    "Monitoring": "._estimation.monitor",
    "TimeSlice": "._estimation.monitor",
    "PlotFile": ".io.plotfiles",
    "plot_files": ".io.plotfiles",
    "region_objective": "._design.objectives",
    "Scans": "._engine.sensors",
    "ScenarioError": "._scenario",
    "scenarios": ".scenarios",
    "Scene": "._engine.scene",
    "PlausibilityWarning": "._engine.scene",
    "Scenario": "._scenario",
    "read_scenario": "._scenario",
    "TangentPlane": "._engine.geodesy",
    "RadarSites": "._engine.geodesy",
    "SegmentEstimate": "._estimation.segment",
    "Sensitivities": "._design.sensitivity",
    "sensitivities": "._design.sensitivity",
    "Sensors": "._engine.sensors",
    "simulate": "._estimation.simulate",
    "simulate_traffic": "._estimation.simulate",
    "RandomTraffic": "._estimation.simulate",
    "TrafficSimulation": "._estimation.simulate",
    "simulate_reports": "._estimation.simulate",
    "site_landscape": "._design.siting",
    "landscape_axes": "._design.siting",
    "SitesResult": "._design.siting",
    "slant_range": "._engine.earth",
    "stack_scenes": "._design.sweep",
    "stream_grid": "._maps.store",
    "StreamedGrid": "._maps.store",
    "Sweep": "._design.sweep",
    "sweep": "._design.sweep",
    "to_rad": "._units",
    "Track": "._estimation.tracks",
    "Truth": "._estimation.simulate",
    "validate": "._estimation.validate",
    "Validation": "._estimation.validate",
    "ZoneResult": "._design.siting",
    "optimise_zones": "._design.campaign",
    "ZonesResult": "._design.campaign",
    "plan_flight": "._design.flight",
    "FlightPlan": "._design.flight",
    "leg_information": "._engine.routes",
    "path_information": "._engine.routes",
    "scan_rates": "._engine.routes",
    "traffic_information": "._design.traffic",
    "TrafficInformation": "._design.traffic",
    "time_to_target": "._design.traffic",
    "TrafficForecast": "._design.traffic",
    "routes_from_plots": "._design.traffic",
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
    from ._design.campaign import ZonesResult as ZonesResult
    from ._design.campaign import optimise_zones as optimise_zones
    from ._design.flight import FlightPlan as FlightPlan
    from ._design.flight import plan_flight as plan_flight
    from ._design.objectives import region_objective as region_objective
    from ._design.sensitivity import Sensitivities as Sensitivities
    from ._design.sensitivity import sensitivities as sensitivities
    from ._design.siting import SitesResult as SitesResult
    from ._design.siting import ZoneResult as ZoneResult
    from ._design.siting import landscape_axes as landscape_axes
    from ._design.siting import optimise_sites as optimise_sites
    from ._design.siting import optimise_zone as optimise_zone
    from ._design.siting import site_landscape as site_landscape
    from ._design.sweep import Sweep as Sweep
    from ._design.sweep import stack_scenes as stack_scenes
    from ._design.sweep import sweep as sweep
    from ._design.traffic import TrafficForecast as TrafficForecast
    from ._design.traffic import TrafficInformation as TrafficInformation
    from ._design.traffic import routes_from_plots as routes_from_plots
    from ._design.traffic import time_to_target as time_to_target
    from ._design.traffic import traffic_information as traffic_information
    from ._engine.biases import KINDS as KINDS
    from ._engine.biases import BiasKind as BiasKind
    from ._engine.coverage import Coverage as Coverage
    from ._engine.coverage import horizon_range as horizon_range
    from ._engine.criteria import J as J
    from ._engine.criteria import J_k as J_k
    from ._engine.criteria import background as background
    from ._engine.criteria import background_k as background_k
    from ._engine.criteria import bias_covariance as bias_covariance
    from ._engine.criterion import Criterion as Criterion
    from ._engine.earth import ground_range as ground_range
    from ._engine.earth import slant_range as slant_range
    from ._engine.geodesy import RadarSites as RadarSites
    from ._engine.geodesy import TangentPlane as TangentPlane
    from ._engine.identifiability import Identifiability as Identifiability
    from ._engine.identifiability import identifiability as identifiability
    from ._engine.information import bias_information as bias_information
    from ._engine.information import pooled_covariance as pooled_covariance
    from ._engine.requests import Balanced as Balanced
    from ._engine.requests import Instants as Instants
    from ._engine.requests import Registration as Registration
    from ._engine.routes import leg_information as leg_information
    from ._engine.routes import path_information as path_information
    from ._engine.routes import scan_rates as scan_rates
    from ._engine.scene import PlausibilityWarning as PlausibilityWarning
    from ._engine.scene import Scene as Scene
    from ._engine.schedule import bias_covariance_scans as bias_covariance_scans
    from ._engine.schedule import bias_covariance_schedule as bias_covariance_schedule
    from ._engine.sensors import Reference as Reference
    from ._engine.sensors import Scans as Scans
    from ._engine.sensors import Sensors as Sensors
    from ._estimation.corrections import Corrections as Corrections
    from ._estimation.estimate import BiasEstimate as BiasEstimate
    from ._estimation.estimate import ChunkReport as ChunkReport
    from ._estimation.estimate import ReferenceFit as ReferenceFit
    from ._estimation.estimate import estimate_biases as estimate_biases
    from ._estimation.monitor import Monitoring as Monitoring
    from ._estimation.monitor import TimeSlice as TimeSlice
    from ._estimation.monitor import monitor as monitor
    from ._estimation.plots import PlotFileError as PlotFileError
    from ._estimation.plots import Plots as Plots
    from ._estimation.reports import Reports as Reports
    from ._estimation.segment import SegmentEstimate as SegmentEstimate
    from ._estimation.segment import estimate_segment as estimate_segment
    from ._estimation.simulate import RandomTraffic as RandomTraffic
    from ._estimation.simulate import TrafficSimulation as TrafficSimulation
    from ._estimation.simulate import Truth as Truth
    from ._estimation.simulate import simulate as simulate
    from ._estimation.simulate import simulate_reports as simulate_reports
    from ._estimation.simulate import simulate_traffic as simulate_traffic
    from ._estimation.tracks import Track as Track
    from ._estimation.validate import Validation as Validation
    from ._estimation.validate import validate as validate
    from ._maps.grid import GridMap as GridMap
    from ._maps.grid import evaluate_grid as evaluate_grid
    from ._maps.store import StreamedGrid as StreamedGrid
    from ._maps.store import stream_grid as stream_grid
    from ._scenario import Scenario as Scenario
    from ._scenario import ScenarioError as ScenarioError
    from ._scenario import load_scenario as load_scenario
    from ._scenario import read_scenario as read_scenario
    from ._scenario import write_scenario as write_scenario
    from ._units import from_rad as from_rad
    from ._units import to_rad as to_rad
    from .io.plotfiles import PlotFile as PlotFile
    from .io.plotfiles import plot_files as plot_files
    from .io.plotfiles import read_plots as read_plots
