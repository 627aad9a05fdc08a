"""The student: a PointNet encoder over O'_t, an MLP over proprioception, fused heads.

:class:`PointNetModel` is an ``rsl_rl.models.MLPModel`` whose latent is not a concatenation
of flat groups but ``[max-pool(MLP_shared(points)), MLP(proprio)]``: a shared per-point MLP
(1x1 convolutions, ReLU) over the ``(N, P, C)`` cloud, max-pooled over the points, beside
an MLP over the (normalised) proprioception. The library's MLP head and its Gaussian
distribution sit on top, so the same class is the actor (with ``distribution_cfg``) and
the critic (without) and plugs into ``rsl_rl``'s ``Distillation`` and ``PPO`` as they are.

:class:`TeacherLabelModel` is the distillation's teacher: the environment already labels
every state the student reaches (the ``"teacher"`` group), so the model returns it.
"""

from __future__ import annotations

import torch
import torch.nn as nn
from rsl_rl.models import MLPModel
from rsl_rl.modules import EmpiricalNormalization

__all__ = ["PointNetEncoder", "PointNetModel", "TeacherLabelModel"]


class PointNetEncoder(nn.Module):
    """Shared per-point MLP and max-pool: ``(B, P, C)`` -> ``(B, widths[-1])``.

    Args:
        in_channels: ``C``.
        widths: widths of the shared layers; ReLU after each but the last.
    """

    def __init__(self, in_channels: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c = in_channels
        for i, w in enumerate(widths):
            layers.append(nn.Linear(c, w))
            if i < len(widths) - 1:
                layers.append(nn.ReLU())
            c = w
        self.mlp = nn.Sequential(*layers)
        self.out_dim = c

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        return self.mlp(points).amax(dim=-2)


class PointNetModel(MLPModel):
    """PointNet + proprioception latent under ``rsl_rl``'s MLP head (module docstring).

    Args:
        obs: an observation ``TensorDict`` (shapes are read from it).
        obs_groups: ``{set: [groups]}``; the set's groups with a point axis
            (``(N, P, C)``) are encoded by the PointNet, the flat ones by the MLP.
        obs_set: which set this model reads (``"student"``, ``"actor"``, ``"critic"``).
        output_dim: action (or value) dimension.
        hidden_dims: widths of the head over the fused features.
        point_widths: widths of the shared per-point MLP.
        proprio_widths: widths of the proprioception MLP.
        activation: activation of the head (``rsl_rl`` name).
        obs_normalization: normalise the flat groups with running statistics.
        distribution_cfg: output distribution (``rsl_rl``), e.g. a Gaussian for the actor.
        relative_to: start index, in the concatenated flat groups, of a 3-vector in the
            points' frame (the ``ee`` position): each point's first layer then also sees
            its xyz minus that vector (3 more input channels), so that "where is the
            handle from the hand" is a per-point feature rather than something the max-pool
            would have to combine with the proprioception after pooling. ``None``: off.
    """

    def __init__(
        self,
        obs,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        hidden_dims: tuple[int, ...] | list[int] = (128, 64),
        point_widths: tuple[int, ...] | list[int] = (64, 128),
        proprio_widths: tuple[int, ...] | list[int] = (64,),
        activation: str = "elu",
        obs_normalization: bool = True,
        distribution_cfg: dict | None = None,
        relative_to: int | None = None,
    ) -> None:
        self.relative_to = relative_to
        self._point_widths = tuple(point_widths)
        self._proprio_widths = tuple(proprio_widths)
        super().__init__(
            obs,
            obs_groups,
            obs_set,
            output_dim,
            hidden_dims=hidden_dims,
            activation=activation,
            obs_normalization=False,
            distribution_cfg=distribution_cfg,
        )
        self.obs_normalization = obs_normalization
        self.obs_normalizer = (
            EmpiricalNormalization(self.flat_dim) if obs_normalization else nn.Identity()
        )

    def _get_obs_dim(self, obs, obs_groups, obs_set):
        groups = list(obs_groups[obs_set])
        self.point_groups = [g for g in groups if obs[g].ndim == 3]
        self.flat_groups = [g for g in groups if obs[g].ndim == 2]
        if len(self.point_groups) != 1:
            raise ValueError(
                f"PointNetModel needs exactly one point group (N, P, C) in {obs_set!r}, "
                f"got {self.point_groups}"
            )
        bad = [g for g in groups if obs[g].ndim not in (2, 3)]
        if bad:
            raise ValueError(f"groups {bad} are neither (N, D) nor (N, P, C)")
        self.flat_dim = sum(int(obs[g].shape[-1]) for g in self.flat_groups)
        channels = int(obs[self.point_groups[0]].shape[-1])
        if self.relative_to is not None:
            if not 0 <= self.relative_to <= self.flat_dim - 3:
                raise ValueError(
                    f"relative_to {self.relative_to} is outside the flat groups "
                    f"({self.flat_dim} values)"
                )
            channels += 3
        self.point_encoder = PointNetEncoder(channels, self._point_widths)
        if self.flat_dim:
            layers: list[nn.Module] = []
            c = self.flat_dim
            for w in self._proprio_widths:
                layers += [nn.Linear(c, w), nn.ELU()]
                c = w
            self.flat_encoder: nn.Module = nn.Sequential(*layers)
            self._flat_out = c
        else:
            self.flat_encoder = nn.Identity()
            self._flat_out = 0
        return groups, self.point_encoder.out_dim + self._flat_out

    def _get_latent_dim(self) -> int:
        return self.point_encoder.out_dim + self._flat_out

    def get_latent(self, obs, masks=None, hidden_state=None) -> torch.Tensor:
        pts = obs[self.point_groups[0]]
        flat = torch.cat([obs[g] for g in self.flat_groups], dim=-1) if self.flat_groups else None
        if self.relative_to is not None:
            ref = flat[..., self.relative_to : self.relative_to + 3]
            pts = torch.cat([pts, pts[..., :3] - ref[..., None, :]], dim=-1)
        feats = [self.point_encoder(pts)]
        if flat is not None:
            feats.append(self.flat_encoder(self.obs_normalizer(flat)))
        return torch.cat(feats, dim=-1)

    def update_normalization(self, obs) -> None:
        if self.obs_normalization and self.flat_groups:
            flat = torch.cat([obs[g] for g in self.flat_groups], dim=-1)
            self.obs_normalizer.update(flat.reshape(-1, self.flat_dim))

    def as_jit(self) -> nn.Module:  # pragma: no cover - the export takes one flat tensor
        raise NotImplementedError("PointNetModel is not exported to TorchScript")

    def as_onnx(self) -> nn.Module:  # pragma: no cover
        raise NotImplementedError("PointNetModel is not exported to ONNX")


class TeacherLabelModel(nn.Module):
    """The teacher of the distillation: returns the environment's ``"teacher"`` labels.

    Args:
        obs, obs_groups, obs_set, output_dim: as for ``rsl_rl`` models; the set must be the
            single ``"teacher"`` group of width ``output_dim``.
    """

    is_recurrent = False
    distribution = None

    def __init__(self, obs, obs_groups, obs_set: str, output_dim: int, **_: object) -> None:
        super().__init__()
        groups = list(obs_groups[obs_set])
        if len(groups) != 1 or int(obs[groups[0]].shape[-1]) != output_dim:
            raise ValueError(f"the teacher reads one ({output_dim},) label group, got {groups}")
        self.group = groups[0]

    def forward(self, obs, *_, **__) -> torch.Tensor:
        return obs[self.group]

    def reset(self, dones=None, hidden_state=None) -> None:
        pass

    def get_hidden_state(self):
        return None

    def detach_hidden_state(self, dones=None) -> None:
        pass

    def update_normalization(self, obs) -> None:
        pass
