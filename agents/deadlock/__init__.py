"""Online deadlock detection and escape by prioritisation, shared by the NMPC and PTF.

The paper leaves deadlocks open ("POIs attracting a single robot in opposite directions",
Sec. VIII) and suggests "an online deadlock detection mechanism to guarantee escape using,
for instance, a prioritization rule". This module is that mechanism; it changes only what
the inner controller sees (one weight per POI), never the controller itself.

Detection (:class:`StallDetector`)
    A *stall* is a robot whose planar speed ``||v_xy||`` stays below ``speed`` [m/s] for
    ``window`` [s] while its heat cost ``xi^T H xi`` rises over that window (ends above
    ``(1 + min_rise)`` times its start) and, with ``require_intent`` (the default), while
    the controller asks for motion in every control period of the window: the mean planar
    speed of its last issued curve, ``||Pi (c_3 - c_0)|| / T_f``, is above
    ``intent_speed``. The robot is then blocked, not waiting: without that condition a
    robot that waits by choice (the paper's asynchronous NMPC parks robots until a heat
    grows, Sec. V-C) counts as stalled. Last, what the controller pursues at the POIs
    *ahead* (within ``heading_angle`` of the issued curve's direction ``Pi (c_3 - c_0)``)
    must grow as well: their heat cost for the NMPC, their rewards for the PTF. A robot
    held at a zone's edge while it cools the POI it heads for (the diffusion (6) reaches
    through the zone) waits productively: its reason to go there decays and it turns by
    itself; a deadlocked one heads for POIs whose pull keeps growing.
    ``heading_angle = 180`` counts every POI (the rule without this condition). After a
    detection the detector starts afresh, so a stall that lasts is detected once per
    window; :attr:`StallDetector.run` counts the detections of one uninterrupted stall
    (the robot slow and asking for motion throughout).

Persistence
    Only a stall that lasts ``persist`` consecutive windows starts an escape (the
    ``persist``-th detection of one uninterrupted stall, and every one after it). A
    robot held for one window that then leaves by itself (the controller turns once the
    pull of another POI wins) is not deadlocked: an escape started there only trades the
    controller's own choice for the detour target's, and was measured to cost more.

Escape (:class:`DeadlockMonitor`)
    At a persistent detection, the POIs *blocked* from where the robot is are the ones it cannot get
    closer to: a POI inside a no-fly zone whose nearest reachable point (the closest point
    of the area outside every zone) is within ``blocked_margin`` of the robot's distance to
    it. The *detour target* is the highest-priority POI that is neither blocked, nor
    uncoverable (no point of its coverage disc reachable), nor a target already tried in
    this chain of escapes (consecutive escapes, each started during the previous one). For the escape window the controller sees every POI but the
    target with its weight scaled by ``escape_weight`` (0: ignored), so it heads for the
    target; normal operation resumes when the target is covered (a robot within the
    coverage radius rho) or after ``escape_time`` seconds. A persistent detection during an
    escape starts a new one with the current target counted as tried.
"""

from .config import DeadlockConfig, deadlock_config
from .detector import StallDetector, planned_heading, planned_speed
from .escape import N_BOUNDARY, DeadlockMonitor, DeadlockStats, monitor_for, reach_distances

__all__ = ["N_BOUNDARY", "DeadlockConfig", "DeadlockMonitor", "DeadlockStats", "StallDetector",
           "deadlock_config", "monitor_for", "planned_heading", "planned_speed",
           "reach_distances"]
