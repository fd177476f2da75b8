"""deburr_lab: a workbench for robotic deburring from laser line scans.

Reproduces and extends Applied Sciences 2022, 12(10), 4852 ("The 3D Deburring Processing
Trajectory Recognition Method ... Based on Random Sample Consensus"): per cross-section,
choose a curve model (:mod:`deburr_lab.models`, :mod:`deburr_lab.selection`), fit it robustly
(:mod:`deburr_lab.fit`), find burrs on the sensor side (:mod:`deburr_lab.burrs`) and place
the cutter (:mod:`deburr_lab.toolpath`); :mod:`deburr_lab.engine` runs those stages on a profile
or a scan, :mod:`deburr_lab.cad` cuts sections and simulates the sensor, :mod:`deburr_lab.sim`
makes data with known truth.

Submodules are imported lazily so that the command line starts fast.
"""
import importlib

__version__ = "0.1.0"

_SUBMODULES = (
    "io", "models", "selection", "fit", "burrs", "toolpath", "engine", "plan", "cad", "sim",
    "studies", "sweep", "viz", "report", "figures", "cli", "errors", "paths",
)

__all__ = list(_SUBMODULES) + ["__version__"]


def __getattr__(name):
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
