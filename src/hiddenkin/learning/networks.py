"""The student: a PointNet encoder over O'_t, an MLP over proprioception, fused heads.

:class:`PointNetModel` is an ``rsl_rl.models.MLPModel`` whose latent is not a concatenation
of flat groups but ``[max-pool(MLP_shared(points)), MLP(proprio)]``: a shared per-point MLP
(1x1 convolutions, ReLU) over the ``(N, P, C)`` cloud, max-pooled over the points, beside
an MLP over the (normalised) proprioception. The library's MLP head and its Gaussian
distribution sit on top, so the same class is the actor (with ``distribution_cfg``) and
the critic (without) and plugs into ``rsl_rl``'s ``Distillation`` and ``PPO`` as they are.

:class:`LatentModel` is the ``latent`` variant's student: the same encoders, and a joint
latent fused with them, from a privileged encoder while training and from an adaptation
module over the recent history at evaluation (:class:`hiddenkin.learning.config.
LatentConfig`).

:class:`TeacherLabelModel` is the distillation's teacher: the environment already labels
every state the student reaches (the ``"teacher"`` group), so the model returns it.
"""

from __future__ import annotations

import torch
import torch.nn as nn
from rsl_rl.models import MLPModel
from rsl_rl.modules import EmpiricalNormalization

__all__ = ["PointNetEncoder", "PointNetModel", "LatentModel", "TeacherLabelModel"]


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


def _elu_layers(c: int, widths: tuple[int, ...]) -> tuple[list[nn.Module], int]:
    """``Linear, ELU`` per width from ``c`` inputs, and the last width."""
    layers: list[nn.Module] = []
    for w in widths:
        layers += [nn.Linear(c, w), nn.ELU()]
        c = w
    return layers, c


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
            layers, c = _elu_layers(self.flat_dim, self._proprio_widths)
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


class LatentModel(PointNetModel):
    """:class:`PointNetModel` with a joint latent ``z`` fused beside its features.

    ``z = LN(MLP(joint))`` (the privileged encoder over the ``joint_group``), or
    ``z~ = LN(CNN(history))`` (the adaptation module over the ``history_group``,
    ``(N, H, D)``: one row per step, oldest first); ``LN`` is a LayerNorm without affine
    parameters. Which one the head sees is :attr:`use_true_latent`: ``True`` while training
    (the policy receives ``z``), ``False`` for evaluation (:class:`~hiddenkin.learning.
    policy.StudentPolicy` sets it). :meth:`latent_matching` is the regulariser that ties
    the two.

    Args:
        obs, obs_groups, obs_set, output_dim: as for :class:`PointNetModel`; the set holds
            the point group, the flat groups, the ``joint_group`` and the ``history_group``.
        latent_dim: size of ``z``.
        encoder_widths: hidden widths of the privileged encoder.
        adapter_channels: channels of the adaptation module's convolutions.
        kernel: their temporal kernel size.
        latent_weight: weight of :meth:`latent_matching`.
        joint_group, history_group: the two groups' names.
        **kw: :class:`PointNetModel` settings.
    """

    def __init__(
        self,
        obs,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        latent_dim: int = 16,
        encoder_widths: tuple[int, ...] | list[int] = (64,),
        adapter_channels: tuple[int, ...] | list[int] = (32, 32),
        kernel: int = 3,
        latent_weight: float = 1.0,
        joint_group: str = "joint",
        history_group: str = "history",
        **kw,
    ) -> None:
        self.joint_group, self.history_group = joint_group, history_group
        self.latent_dim = int(latent_dim)
        self._encoder_widths = tuple(encoder_widths)
        self._adapter_channels = tuple(adapter_channels)
        self._kernel = int(kernel)
        self.latent_weight = float(latent_weight)
        super().__init__(obs, obs_groups, obs_set, output_dim, **kw)
        self.use_true_latent = True

    def _get_obs_dim(self, obs, obs_groups, obs_set):
        groups = list(obs_groups[obs_set])
        for g in (self.joint_group, self.history_group):
            if g not in groups:
                raise ValueError(f"LatentModel needs the {g!r} group in {obs_set!r}")
        rest = [g for g in groups if g not in (self.joint_group, self.history_group)]
        _, dim = super()._get_obs_dim(obs, {obs_set: rest}, obs_set)
        joint, hist = obs[self.joint_group], obs[self.history_group]
        if joint.ndim != 2 or hist.ndim != 3:
            raise ValueError(
                f"the {self.joint_group!r} group must be (N, D) and {self.history_group!r} "
                f"(N, H, D), got {tuple(joint.shape)} and {tuple(hist.shape)}"
            )
        j_dim, (h_len, h_dim) = int(joint.shape[-1]), (int(hist.shape[1]), int(hist.shape[2]))
        self.joint_normalizer = EmpiricalNormalization(j_dim)
        self.history_normalizer = EmpiricalNormalization(h_dim)
        layers, c = _elu_layers(j_dim, self._encoder_widths)
        self.encoder = nn.Sequential(
            nn.Sequential(*layers, nn.Linear(c, self.latent_dim)),
            nn.LayerNorm(self.latent_dim, elementwise_affine=False),
        )
        convs: list[nn.Module] = []
        c, length = h_dim, h_len
        for w in self._adapter_channels:
            convs += [nn.Conv1d(c, w, self._kernel), nn.ELU()]
            c, length = w, length - self._kernel + 1
        if length < 1:
            raise ValueError(f"a history of {h_len} steps is too short for the adapter")
        self.adapter = nn.Sequential(
            *convs,
            nn.Flatten(),
            nn.Linear(c * length, self.latent_dim),
            nn.LayerNorm(self.latent_dim, elementwise_affine=False),
        )
        return groups, dim + self.latent_dim

    def _get_latent_dim(self) -> int:
        return super()._get_latent_dim() + self.latent_dim

    def true_latent(self, obs) -> torch.Tensor:
        """``z`` from the privileged joint group."""
        return self.encoder(self.joint_normalizer(obs[self.joint_group]))

    def estimated_latent(self, obs) -> torch.Tensor:
        """``z~`` from the history group."""
        h = obs[self.history_group]
        n, t, d = h.shape
        h = self.history_normalizer(h.reshape(n * t, d)).reshape(n, t, d)
        return self.adapter(h.transpose(1, 2))

    def get_latent(self, obs, masks=None, hidden_state=None) -> torch.Tensor:
        z = self.true_latent(obs) if self.use_true_latent else self.estimated_latent(obs)
        return torch.cat([super().get_latent(obs, masks, hidden_state), z], dim=-1)

    def latent_matching(self, obs) -> torch.Tensor:
        """``latent_weight * mean ||z~ - z||^2``: it trains the adaptation module to
        predict ``z`` and keeps ``z`` predictable from what the policy can observe."""
        return (
            self.latent_weight
            * (self.estimated_latent(obs) - self.true_latent(obs)).pow(2).sum(-1).mean()
        )

    def update_normalization(self, obs) -> None:
        super().update_normalization(obs)
        if self.obs_normalization:
            j = obs[self.joint_group]
            self.joint_normalizer.update(j.reshape(-1, j.shape[-1]))
            h = obs[self.history_group]
            self.history_normalizer.update(h.reshape(-1, h.shape[-1]))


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
