"""The robots' radio as a model: links, per-link delays, seeded drops, mailboxes.

Every ``broadcast_period`` control periods a robot sends one message to each other robot
(:class:`Message`): at the end of period k (time ``t = k control_dt``) it carries the
robot's position at t, the curve it is executing (issued at ``t - control_dt``) and, under
a consensus heat map, its heat estimate at t. On the link sender -> receiver the message is

* not sent while the link is down (``graph``: ``complete``, ``fixed`` edges, or ``range``:
  the two robots farther apart than ``radius`` at t);
* lost with probability ``drop_probability``, drawn from a :class:`numpy.random.Generator`
  that the env seeds at ``reset(seed=...)``. One uniform number is drawn for every ordered
  pair at every broadcast, whether or not the link is up, so the same seed draws the same
  numbers in every configuration: a message lost at drop probability 0.2 is also lost at
  0.5 (common random numbers);
* otherwise delivered ``delay`` periods later: a receiver sees it from the end of period
  ``k + delay`` on. With no delay that is the paper's timing: at the next decision every
  agent knows the curves the others issued one period earlier.

A receiver's mailbox keeps the newest message of each sender (by send time; an older one
arriving late does not replace it) and knows, before anything arrived, each robot's start
and hold curve (the deployment, known in advance; :attr:`Network.received` stays False
until a real message arrived). A dropped message never reaches a mailbox; every
transmission is in :attr:`Network.log`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .schema import Communication

__all__ = ["Message", "Network", "Transmission", "adjacency"]

F = NDArray[np.float64]


@dataclass
class Message:
    """One robot's broadcast (the same object reaches every receiver; read it, do not change it)."""

    sender: int  #: index of the sending robot
    sent_step: int  #: control period at whose end it was sent (0: the deployment)
    issued_step: int  #: period at whose start its curve was issued (sent_step - 1, or 0)
    sent_at: float  #: ``sent_step control_dt`` [s]; ``position`` is the sender's then
    issued_at: float  #: ``issued_step control_dt`` [s], the time origin of ``control_points``
    position: F  #: (3,) sender position at ``sent_at`` (UGV: point P)
    control_points: F  #: (4, 3) the curve it executes, issued at ``issued_at``
    xi: F | None = field(default=None)  #: (M,) its heat estimate at ``sent_at`` (consensus)


class Transmission(NamedTuple):
    """One message on one link."""

    sent_step: int
    sender: int
    receiver: int
    in_range: bool  #: the link was up when it was sent
    dropped: bool  #: lost by the drop draw (only when in range)
    delivered_step: int  #: period at whose end it arrives; -1 when not delivered


def adjacency(comms: Communication, names: list[str], p: F | None = None) -> NDArray[np.bool_]:
    """The communication graph now: ``A[k, j]`` True when robot k reaches robot j.

    Parameters
    ----------
    comms : Communication
        The scenario's section (``graph``, ``radius``, ``edges``).
    names : list of str
        Agent names, scenario order (``edges`` may use names or indices).
    p : ndarray, shape (N, 3), optional
        Positions; needed by the ``range`` graph (3-D distance <= ``radius``).
    """
    n = len(names)
    if comms.graph == "complete":
        a = np.ones((n, n), bool)
    elif comms.graph == "fixed":
        a = np.zeros((n, n), bool)
        for u, v in comms.edges:
            i = u if isinstance(u, int) else names.index(u)
            k = v if isinstance(v, int) else names.index(v)
            a[i, k] = a[k, i] = True
    else:
        if p is None:
            raise ValueError("a range graph needs the robots' positions")
        d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
        a = d <= comms.radius
    np.fill_diagonal(a, False)
    return a


class Network:
    """Links, in-flight messages and every receiver's mailbox (module docstring).

    Parameters
    ----------
    comms : Communication
        The scenario's ``communication`` section.
    names : list of str
        Agent names, scenario order.
    control_dt : float
        Control period [s].
    """

    def __init__(self, comms: Communication, names: list[str], control_dt: float) -> None:
        self.comms = comms
        self.names = list(names)
        self.n = n = len(names)
        self.control_dt = float(control_dt)
        d = comms.delay
        self.delay = (np.array(d, int) if isinstance(d, list) else np.full((n, n), d, int))
        self.period = int(comms.broadcast_period)
        self.p_drop = float(comms.drop_probability)
        self._static = None if comms.graph == "range" else adjacency(comms, self.names)
        self._rng: np.random.Generator | None = None
        self.latest: list[list[Message]] = []
        self.received = np.zeros((n, n), bool)
        self.log: list[Transmission] = []
        self._in_flight: dict[int, list[tuple[int, Message]]] = {}

    def reset(self, rng: np.random.Generator, p0: F, cp0: F) -> None:
        """Empty the links; every mailbox holds the deployment (starts, hold curves).

        Parameters
        ----------
        rng : numpy.random.Generator
            The drops' generator of this episode.
        p0 : ndarray, shape (N, 3)
            Start positions.
        cp0 : ndarray, shape (N, 4, 3)
            The hold curves issued at t = 0.
        """
        self._rng = rng
        prior = [Message(r, 0, 0, 0.0, 0.0, p0[r].copy(), cp0[r].copy()) for r in range(self.n)]
        self.latest = [list(prior) for _ in range(self.n)]
        self.received[:] = False
        self.log = []
        self._in_flight = {}

    def links(self, p: F) -> NDArray[np.bool_]:
        """The graph at positions ``p`` (N, 3): ``A[k, j]``, k reaches j."""
        return self._static if self._static is not None else adjacency(
            self.comms, self.names, p)

    def broadcast(self, step: int, p: F, cp: F) -> list[Message]:
        """Send the messages due at the end of period ``step`` (none between broadcasts).

        Parameters
        ----------
        step : int
            Periods done (>= 1); the time now is ``step control_dt``.
        p : ndarray, shape (N, 3)
            Positions now.
        cp : ndarray, shape (N, 4, 3)
            The curves being executed, issued at the start of the period.

        Returns
        -------
        list of Message
            The messages sent (one per robot), to be completed with the heat estimates
            before :meth:`deliver` hands them over.
        """
        if self._rng is None:
            raise RuntimeError("Network.reset() must be called before broadcast()")
        if step % self.period:
            return []
        n = self.n
        up = self.links(p)
        lost = self._rng.random((n, n)) < self.p_drop  # every pair, every broadcast
        dt = self.control_dt
        sent = [Message(k, step, step - 1, step * dt, (step - 1) * dt, p[k].copy(), cp[k].copy())
                for k in range(n)]
        for k in range(n):
            for j in range(n):
                if j == k:
                    continue
                ok = bool(up[k, j]) and not lost[k, j]
                due = step + int(self.delay[k, j]) if ok else -1
                self.log.append(Transmission(step, k, j, bool(up[k, j]),
                                             bool(up[k, j] and lost[k, j]), due))
                if ok:
                    self._in_flight.setdefault(due, []).append((j, sent[k]))
        return sent

    def deliver(self, step: int) -> list[tuple[int, Message]]:
        """Hand over the messages that arrive at the end of period ``step``.

        Returns
        -------
        list of (receiver, Message)
            Every arrival, each once; the mailboxes keep the newest message per sender.
        """
        arrived = self._in_flight.pop(step, [])
        for j, msg in arrived:
            box = self.latest[j]
            if msg.sent_step >= box[msg.sender].sent_step:
                box[msg.sender] = msg
            self.received[j, msg.sender] = True
        return arrived

    def counts(self) -> dict[str, int]:
        """Transmissions so far: sent (in range), dropped, out of range, delivered (or in
        flight)."""
        in_range = sum(tr.in_range for tr in self.log)
        dropped = sum(tr.dropped for tr in self.log)
        return {"sent": in_range, "dropped": dropped, "out_of_range": len(self.log) - in_range,
                "delivered": in_range - dropped}
