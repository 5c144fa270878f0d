"""Robot kinds as plant types (Sec. IV) and the team that runs them.

One module per kind (:mod:`.uav`, :mod:`.ugv`), each a :class:`~.plant.Plant` registered
under the scenario's ``kind``; :class:`~.team.Team` holds the state of all robots and
calls each plant on its robots' rows. Importing the package registers the packaged kinds.
"""

from .buffered import BufferedFunction, _unpack
from .plant import PLANTS, Plant, plant, register_plant
from .team import Team
from .uav import UAV, double_integrator, saturate, uav_tracking_law
from .ugv import UGV

__all__ = ["PLANTS", "UAV", "UGV", "BufferedFunction", "Plant", "Team", "double_integrator",
           "plant", "register_plant", "saturate", "uav_tracking_law"]
