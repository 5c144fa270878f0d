"""A permutation-invariant features extractor: POIs and teammates as sets (deep sets and
attention pooling), for SB3's actor and critic.

:class:`SetExtractor` reads an observation in a :class:`~agents.rl.tokens.TokenLayout`
(own state, POI tokens ``[dx, dy, xi, present]``, teammate tokens ``[15 entries,
present]``). Every POI token goes through the same network ``phi`` (with the agent's own
velocity, so that a POI ahead and one behind differ); the tokens are pooled by a masked
mean, a masked maximum and one attention head whose query comes from the agent's own
state. The teammates are pooled the same way (mean and maximum). A token with
``present = 0`` (padding, or a POI the event mask switches off) changes nothing, and the
pooled features do not depend on the order of the tokens, so one set of weights serves
any number of POIs and teammates: the weights do not depend on ``m_max`` or ``n_max``,
and a network built for a larger layout loads them unchanged.

Inputs are scaled inside the network by fixed constants (positions by the campaign
area's 6 m; the heat as ``log(1 + xi)`` and ``xi / 10``) instead of per-entry running
statistics, which would give every token slot its own scale and break the invariance.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from .tokens import MATE_WIDTH, SELF_WIDTH, TokenLayout

__all__ = ["SetExtractor", "set_policy_kwargs"]

_LENGTH = 6.0  # [m] position scale (the campaign area's side)
_NEG = -1e9


def _mlp(n_in: int, width: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(n_in, width), nn.Tanh(), nn.Linear(width, width),
                         nn.Tanh())


def _masked_mean_max(h: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
    """Mean and maximum over the tokens with ``present`` (zeros for an empty set)."""
    w = present.unsqueeze(-1)
    count = w.sum(dim=-2)
    mean = (h * w).sum(dim=-2) / count.clamp(min=1.0)
    mx = h.masked_fill(w < 0.5, _NEG).amax(dim=-2)
    mx = torch.where(count > 0.5, mx, torch.zeros_like(mx))
    return torch.cat([mean, mx], dim=-1)


class SetExtractor(BaseFeaturesExtractor):
    """Deep sets over the POIs and the teammates, one attention head over the POIs.

    Parameters
    ----------
    observation_space : gymnasium.spaces.Box
        Of size ``TokenLayout(m_max, n_max).size``.
    m_max, n_max : int
        The layout (:class:`agents.rl.tokens.TokenLayout`).
    width : int
        Width of every embedding (default 64).
    """

    def __init__(self, observation_space: spaces.Box, m_max: int, n_max: int = 1,
                 width: int = 64) -> None:
        self.layout = TokenLayout(int(m_max), int(n_max))
        if observation_space.shape != (self.layout.size,):
            raise ValueError(f"observation_space: shape {observation_space.shape} is not the"
                             f" set layout's ({self.layout.size},) for m_max={m_max},"
                             f" n_max={n_max}")
        w = int(width)
        features = 4 * w + (2 * w if self.layout.n_max > 1 else 0)
        super().__init__(observation_space, features)
        self.width = w
        self.self_net = _mlp(SELF_WIDTH, w)
        self.poi_net = _mlp(7, w)  # [dx, dy, |d|, log(1 + xi), xi / 10, v_x, v_y]
        self.query = nn.Linear(w, w)
        self.key = nn.Linear(w, w)
        self.value = nn.Linear(w, w)
        self.mate_net = _mlp(MATE_WIDTH - 1 + 1, w) if self.layout.n_max > 1 else None

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        own, pois, mates = self.layout.split(observations)
        s = own.clone()
        s[..., :3] = s[..., :3] / _LENGTH
        e_self = self.self_net(s)
        present = (pois[..., 3] > 0.5).to(pois.dtype)
        d = pois[..., :2] / _LENGTH
        xi = pois[..., 2:3].clamp(min=0.0)
        vel = own[..., None, 3:5].expand(d.shape)
        tok = torch.cat([d, d.norm(dim=-1, keepdim=True), torch.log1p(xi), xi / 10.0, vel],
                        dim=-1)
        h = self.poi_net(tok)
        score = (self.key(h) * self.query(e_self).unsqueeze(-2)).sum(-1) / math.sqrt(self.width)
        score = score.masked_fill(present < 0.5, _NEG)
        att = torch.softmax(score, dim=-1) * present  # an empty set gives zeros
        pooled = (att.unsqueeze(-1) * self.value(h)).sum(dim=-2)
        parts = [e_self, pooled, _masked_mean_max(h, present)]
        if self.mate_net is not None:
            mp = (mates[..., -1] > 0.5).to(mates.dtype)
            m_in = torch.cat([mates[..., :-1] / _LENGTH,
                              mates[..., :3].norm(dim=-1, keepdim=True) / _LENGTH], dim=-1)
            parts.append(_masked_mean_max(self.mate_net(m_in), mp))
        return torch.cat(parts, dim=-1)


def set_policy_kwargs(layout: TokenLayout, net_arch: list[int] | None = None,
                      width: int = 64, share: bool = True) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` of an actor-critic on :class:`SetExtractor` features (one
    extractor for both, or one each with ``share=False``)."""
    return {"features_extractor_class": SetExtractor,
            "features_extractor_kwargs": {**layout.to_dict(), "width": int(width)},
            "share_features_extractor": bool(share),
            "net_arch": list(net_arch or [128, 128])}
