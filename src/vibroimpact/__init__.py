"""vibroimpact: a pinned-pinned Euler-Bernoulli beam striking a rigid stop, simulated fast and
with certified event location, and swept over parameters into xarray/netCDF datasets."""

from ._version import __version__  # noqa: E402

from .scene import Scene, load_scene  # noqa: E402
from .engine import simulate  # noqa: E402
from .analysis import displacement_field, impact_map, open_results, orbit_labels  # noqa: E402
from .convergence import run_convergence  # noqa: E402
from .units import to_si  # noqa: E402
from .engine.stability import stroboscopic_map  # noqa: E402
from .engine.orbits import periodic_orbit  # noqa: E402
from .continuation import continuation, switch_branch  # noqa: E402

__all__ = ["Scene", "load_scene", "simulate", "__version__"]
__all__ += ["open_results", "orbit_labels", "impact_map", "displacement_field"]
__all__ += ["run_convergence", "to_si", "stroboscopic_map", "periodic_orbit"]
__all__ += ["continuation", "switch_branch"]
