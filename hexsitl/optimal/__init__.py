"""Time-optimal flight of any body through a track's gates (CasADi + IPOPT), checked in hexsitl's simulator.

`solve_optimal(airframe, track, physics)` returns an `OptimalResult`: the minimum-time flight from
the fitness flight's start through the gates by the env's rule, its lap times, the optimal
fitness (gates within the 12 s fitness flight) and IPOPT's status. See docs/optimal.md.
"""

from hexsitl.optimal.config import OptimalConfig
from hexsitl.optimal.result import OptimalResult
from hexsitl.optimal.solve import solve_optimal

__all__ = ["OptimalConfig", "OptimalResult", "solve_optimal"]
