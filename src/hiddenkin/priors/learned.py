"""The learned prior: a mixture density network over (type, axis, pivot) given appearance.

The part's points are summarised in its panel frame (``hiddenkin.priors.panel``) by
hand-crafted, rotation-invariant features: panel size and aspect, where the handle cue sits
and how it is oriented, the shape of what stands off the front in the points themselves
(a bar, a knob, an edge pull), and where the part sits in the object. A small MLP maps them to

- type logits (revolute / prismatic / fixed);
- revolute: a mixture of ``revolute_components`` diagonal Gaussians over the axis (panel
  frame) and the canonical pivot (panel frame, relative to the panel centre, normalised by
  the half extents along the panel and by ``PIVOT_NORMAL_SCALE`` along the normal);
- prismatic: a mixture of ``prismatic_components`` diagonal Gaussians over the axis.

Sampling is stratified importance sampling: every type receives at least
``min_type_fraction`` of the K particles, components are drawn from tempered mixture
weights and Gaussians with inflated scales, and each particle's log-weight is the model's
log-density (its confidence) minus the proposal's. The weighted set represents the model's
distribution while keeping particles on every joint type, so a later belief update can
recover from a confidently wrong appearance.

Checkpoints are a ``.npz`` of arrays (``numpy.load(..., allow_pickle=False)``) and a JSON
of the configuration beside it, holding the SHA-256 of the arrays: no pickled code.

Sizes: ``N`` environments, ``K`` particles, ``F`` features, ``C`` mixture components.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from hiddenkin.articulation.joints import Hypotheses, JointType, canonical_pivot
from hiddenkin.priors.base import PartObservation
from hiddenkin.priors.panel import Panel, finite_handle_dir, finite_handle_pos, fit_panel
from hiddenkin.priors.particles import allocate

__all__ = [
    "LearnedPriorConfig",
    "MixtureDensityNet",
    "LearnedPrior",
    "part_features",
    "joint_targets",
    "NUM_FEATURES",
    "default_checkpoint",
    "CheckpointError",
]

FORMAT = "hiddenkin.learned_prior"
FORMAT_VERSION = 1
PIVOT_NORMAL_SCALE = 0.05
NUM_FEATURES = 31
# Points farther than this (m) in front of the panel's front face belong to the handle.
_STANDOFF = 0.012
_LOG_STD_MIN, _LOG_STD_MAX = math.log(0.003), math.log(2.0)
_LOG_2PI = math.log(2 * math.pi)


def default_checkpoint() -> Path:
    """Path of the checkpoint shipped with the package."""
    return Path(str(resources.files("hiddenkin.priors").joinpath("checkpoints/learned.npz")))


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupted, or does not match the model."""


# --------------------------------------------------------------------------- features
def part_features(obs: PartObservation, panel: Panel | None = None) -> Tensor:
    """Rotation-invariant appearance features in the panel frame.

    Args:
        obs: the observation.
        panel: its fitted panel (fitted here when omitted).

    Returns:
        ``(N, NUM_FEATURES)`` features (missing cues are zeros with a presence flag).
    """
    panel = fit_panel(obs) if panel is None else panel
    dt = panel.centre.dtype
    w, h = panel.half_extent.unbind(-1)
    hpos, has_h = finite_handle_pos(obs)
    hdir, has_d = finite_handle_dir(obs)
    hl = panel.to_local(hpos)
    dl = panel.to_local(hdir, direction=True)
    fh = has_h.to(dt)
    fd = has_d.to(dt)
    handle = torch.stack(
        [
            fh,
            fh * (hl[:, 0] / w).clamp(-2, 2),
            fh * (hl[:, 1] / h).clamp(-2, 2),
            fh * 10 * hl[:, 0].clamp(-1, 1),
            fh * 10 * hl[:, 1].clamp(-1, 1),
            fh * 10 * hl[:, 2].clamp(-0.3, 0.3),
            fd,
            fd * dl[:, 0] ** 2,
            fd * dl[:, 1] ** 2,
            fd * dl[:, 2] ** 2,
        ],
        -1,
    )
    n = panel.centre.shape[0]
    obj = torch.zeros(n, 7, dtype=dt, device=panel.centre.device)
    if obs.object_points is not None:
        op = obs.object_points.to(dt)
        ov = torch.isfinite(op).all(-1)
        ol = panel.to_local(torch.where(ov[..., None], op, 0.0))
        big = torch.finfo(dt).max
        lo = torch.where(ov[..., None], ol, big).amin(1)
        hi = torch.where(ov[..., None], ol, -big).amax(1)
        has_o = ov.any(-1)
        box = torch.cat([lo, hi], -1).clamp(-3, 3) * 3
        obj = torch.where(has_o[:, None], torch.cat([has_o[:, None].to(dt), box], -1), obj)
    shape = torch.stack(
        [
            torch.log(w),
            torch.log(h),
            torch.log(w / h),
            10 * panel.thickness.clamp(0, 0.3),
            10 * w,
            10 * h,
            panel.normal[:, 2],
        ],
        -1,
    )
    return torch.cat([shape, handle, obj, _protrusion_features(obs, panel)], -1)


def _protrusion_features(obs: PartObservation, panel: Panel) -> Tensor:
    """``(N, 7)`` shape of what stands off the front (the handle, seen in the points).

    Independent of the handle cue: presence flag, fraction of points, centre (normalised),
    spread along horizontal and vertical (m, x10), and the farthest standoff (m, x10).
    """
    pp = obs.part_points.to(panel.centre.dtype)
    valid = torch.isfinite(pp).all(-1)
    loc = panel.to_local(torch.where(valid[..., None], pp, 0.0))
    out = valid & (loc[..., 2] > _STANDOFF)
    cnt = out.sum(-1)
    has = cnt >= 3
    c = cnt.clamp_min(1).to(pp.dtype)[:, None]
    m = torch.where(out[..., None], loc, 0.0)
    mean = m.sum(1) / c
    var = (torch.where(out[..., None], loc - mean[:, None], 0.0) ** 2).sum(1) / c
    frac = cnt.to(pp.dtype) / valid.sum(-1).to(pp.dtype)
    feats = torch.stack(
        [
            has.to(pp.dtype),
            frac,
            (mean[:, 0] / panel.half_extent[:, 0]).clamp(-2, 2),
            (mean[:, 1] / panel.half_extent[:, 1]).clamp(-2, 2),
            10 * var[:, 0].sqrt(),
            10 * var[:, 1].sqrt(),
            10 * torch.where(out, loc[..., 2], 0.0).amax(-1).clamp(max=0.3),
        ],
        -1,
    )
    return torch.where(has[:, None], feats, 0.0)


def joint_targets(panel: Panel, axis: Tensor, pivot: Tensor) -> tuple[Tensor, Tensor]:
    """Ground-truth joints in the panel frame (the network's regression targets).

    Args:
        panel: fitted panels.
        axis: ``(N, 3)`` signed unit axes (world).
        pivot: ``(N, 3)`` points on the axes (world).

    Returns:
        ``(N, 3)`` local axes and ``(N, 3)`` normalised local canonical pivots.
    """
    a_loc = panel.to_local(axis, direction=True)
    p = canonical_pivot(axis, pivot, panel.centre)
    return a_loc, _normalise_pivot(panel, panel.to_local(p))


def _pivot_scale(panel: Panel) -> Tensor:
    n = panel.half_extent.shape[0]
    s = torch.full(
        (n, 1), PIVOT_NORMAL_SCALE, dtype=panel.half_extent.dtype, device=panel.half_extent.device
    )
    return torch.cat([panel.half_extent, s], -1)  # (N, 3)


def _normalise_pivot(panel: Panel, p_loc: Tensor) -> Tensor:
    return p_loc / _pivot_scale(panel)


# --------------------------------------------------------------------------- model
@dataclass(frozen=True)
class LearnedPriorConfig:
    """Network shape and sampling settings of the learned prior.

    Attributes:
        hidden: width of the MLP's hidden layers.
        layers: number of hidden layers.
        revolute_components: Gaussians in the revolute mixture (axis + pivot).
        prismatic_components: Gaussians in the prismatic mixture (axis).
        type_floor: least prior mass of each joint type (the network's type probabilities
            are mixed with this much of a uniform), so no type is ever ruled out.
        min_type_fraction: least fraction of the K particles given to each joint type.
        type_temperature: temperature of the type proposal (> 1 flattens it).
        component_temperature: temperature of the component proposal.
        scale_inflation: factor on the Gaussian scales of the proposal (>= 1 spreads).
    """

    hidden: int = 256
    layers: int = 2
    revolute_components: int = 4
    prismatic_components: int = 2
    type_floor: float = 0.01
    min_type_fraction: float = 0.1
    type_temperature: float = 2.0
    component_temperature: float = 1.5
    scale_inflation: float = 1.25

    def __post_init__(self) -> None:
        checks = {
            "hidden": self.hidden >= 1,
            "layers": self.layers >= 1,
            "revolute_components": self.revolute_components >= 1,
            "prismatic_components": self.prismatic_components >= 1,
            "type_floor": 0 < self.type_floor < 1 / 3,
            "min_type_fraction": 0 <= self.min_type_fraction <= 1 / 3,
            "type_temperature": self.type_temperature > 0,
            "component_temperature": self.component_temperature > 0,
            "scale_inflation": self.scale_inflation >= 1,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"LearnedPriorConfig.{name} out of range: {getattr(self, name)}")

    def architecture(self) -> dict:
        """The fields that fix the network's parameter shapes."""
        return {
            k: getattr(self, k)
            for k in ("hidden", "layers", "revolute_components", "prismatic_components")
        }


@dataclass(frozen=True)
class MixtureParams:
    """Network outputs for a batch.

    Attributes:
        type_logits: ``(N, 3)``.
        rev_logits: ``(N, Cr)`` revolute component logits.
        rev_mean: ``(N, Cr, 6)`` axis (3) and normalised pivot (3) means.
        rev_log_std: ``(N, Cr, 6)``.
        pri_logits: ``(N, Cp)``.
        pri_mean: ``(N, Cp, 3)`` axis means.
        pri_log_std: ``(N, Cp, 3)``.
    """

    type_logits: Tensor
    rev_logits: Tensor
    rev_mean: Tensor
    rev_log_std: Tensor
    pri_logits: Tensor
    pri_mean: Tensor
    pri_log_std: Tensor


class MixtureDensityNet(nn.Module):
    """MLP from standardised features to type logits and per-type Gaussian mixtures."""

    def __init__(self, config: LearnedPriorConfig, num_features: int = NUM_FEATURES) -> None:
        super().__init__()
        self.config = config
        cr, cp = config.revolute_components, config.prismatic_components
        dims = [num_features] + [config.hidden] * config.layers
        body: list[nn.Module] = []
        for a, b in zip(dims[:-1], dims[1:], strict=True):
            body += [nn.Linear(a, b), nn.SiLU()]
        self.body = nn.Sequential(*body)
        self.out_sizes = [3, cr, cr * 6, cr * 6, cp, cp * 3, cp * 3]
        self.head = nn.Linear(config.hidden, sum(self.out_sizes))
        self.register_buffer("feature_mean", torch.zeros(num_features))
        self.register_buffer("feature_std", torch.ones(num_features))

    def forward(self, features: Tensor) -> MixtureParams:
        """Mixture parameters for ``(N, F)`` raw (unstandardised) features."""
        x = (features - self.feature_mean) / self.feature_std
        out = self.head(self.body(x)).split(self.out_sizes, -1)
        cr, cp = self.config.revolute_components, self.config.prismatic_components
        n = features.shape[0]
        clamp = lambda t: t.clamp(_LOG_STD_MIN, _LOG_STD_MAX)  # noqa: E731
        return MixtureParams(
            out[0],
            out[1],
            out[2].reshape(n, cr, 6),
            clamp(out[3].reshape(n, cr, 6)),
            out[4],
            out[5].reshape(n, cp, 3),
            clamp(out[6].reshape(n, cp, 3)),
        )


def _diag_log_prob(x: Tensor, mean: Tensor, log_std: Tensor) -> Tensor:
    """``(..., C)`` log N(x; mean, diag std^2) for ``x`` ``(..., 1, D)``."""
    z = (x - mean) * torch.exp(-log_std)
    return -0.5 * (z * z).sum(-1) - log_std.sum(-1) - 0.5 * mean.shape[-1] * _LOG_2PI


def _mixture_log_prob(x: Tensor, logits: Tensor, mean: Tensor, log_std: Tensor) -> Tensor:
    """``(...)`` log-density of ``x`` ``(..., D)`` under the mixture ``(..., C, D)``."""
    comp = _diag_log_prob(x[..., None, :], mean, log_std)
    return torch.logsumexp(torch.log_softmax(logits, -1) + comp, -1)


def mixture_nll(params: MixtureParams, types: Tensor, rev_x: Tensor, pri_x: Tensor) -> Tensor:
    """``(N,)`` negative log-likelihood of the true joints.

    Args:
        params: network outputs.
        types: ``(N,)`` true types.
        rev_x: ``(N, 6)`` local axis and normalised pivot (used where revolute).
        pri_x: ``(N, 3)`` local axis (used where prismatic).
    """
    lp_type = torch.log_softmax(params.type_logits, -1).gather(1, types[:, None])[:, 0]
    lp_rev = _mixture_log_prob(rev_x, params.rev_logits, params.rev_mean, params.rev_log_std)
    lp_pri = _mixture_log_prob(pri_x, params.pri_logits, params.pri_mean, params.pri_log_std)
    lp = (
        lp_type
        + torch.where(types == JointType.REVOLUTE, lp_rev, 0.0)
        + torch.where(types == JointType.PRISMATIC, lp_pri, 0.0)
    )
    return -lp


def _temper(logits: Tensor, temperature: float) -> Tensor:
    return torch.log_softmax(torch.log_softmax(logits, -1) / temperature, -1)


def _sample_mixture(
    logits: Tensor,
    mean: Tensor,
    log_std: Tensor,
    k: int,
    cfg: LearnedPriorConfig,
    generator: torch.Generator,
) -> tuple[Tensor, Tensor]:
    """K draws per env from the inflated proposal and their ``log p - log q``.

    Returns:
        ``(N, K, D)`` samples and ``(N, K)`` log importance ratios.
    """
    n, c, dim = mean.shape
    log_q_comp = _temper(logits, cfg.component_temperature)  # (N, C)
    u = torch.rand(n, k, generator=generator, dtype=mean.dtype, device=mean.device)
    cdf = log_q_comp.exp().cumsum(-1)
    comp = torch.searchsorted(cdf.contiguous(), u.contiguous()).clamp_max(c - 1)  # (N, K)
    idx = comp[..., None].expand(-1, -1, dim)
    mu = torch.gather(mean, 1, idx)
    ls_q = torch.gather(log_std, 1, idx) + math.log(cfg.scale_inflation)
    eps = torch.randn(n, k, dim, generator=generator, dtype=mean.dtype, device=mean.device)
    x = mu + eps * ls_q.exp()
    ls_inf = log_std + math.log(cfg.scale_inflation)
    log_q = torch.logsumexp(
        log_q_comp[:, None] + _diag_log_prob(x[..., None, :], mean[:, None], ls_inf[:, None]), -1
    )
    log_p = torch.logsumexp(
        torch.log_softmax(logits, -1)[:, None]
        + _diag_log_prob(x[..., None, :], mean[:, None], log_std[:, None]),
        -1,
    )
    return x, log_p - log_q


# --------------------------------------------------------------------------- prior
@dataclass(frozen=True, eq=False)
class LearnedPrior:
    """The learned generative prior (see the module docstring).

    Attributes:
        model: the trained network (evaluation mode).
        config: sampling settings and the architecture.
        meta: free-form facts about training (JSON-serialisable).
        name: registry name.
    """

    model: MixtureDensityNet
    config: LearnedPriorConfig
    meta: dict = field(default_factory=dict)
    name: str = "learned"

    @classmethod
    def untrained(cls, config: LearnedPriorConfig | None = None, seed: int = 0) -> LearnedPrior:
        """A freshly initialised prior (the start of training)."""
        cfg = config or LearnedPriorConfig()
        torch.manual_seed(seed)
        return cls(MixtureDensityNet(cfg).eval(), cfg)

    def params(self, obs: PartObservation, panel: Panel | None = None) -> MixtureParams:
        """Network outputs for an observation (float32, no gradient)."""
        feats = part_features(obs, panel).to(torch.float32)
        with torch.no_grad():
            return self.model(feats)

    def sample(
        self, obs: PartObservation, num_particles: int, generator: torch.Generator
    ) -> Hypotheses:
        """Draw K weighted hypotheses per environment.

        Args:
            obs: the initial observation.
            num_particles: K (at least 6: two per type when the side is unknown).
            generator: random source.

        Returns:
            ``Hypotheses`` whose weighted set represents the model's distribution.
        """
        if num_particles < 6:
            raise ValueError(f"num_particles must be >= 6, got {num_particles}")
        panel = fit_panel(obs)
        known = panel.outward_known
        if bool(known.all()):
            return self._sample_side(obs, panel, num_particles, generator)
        # Unknown outward side: half the particles (and half the mass) per side.
        k1 = (num_particles + 1) // 2
        full = self._sample_side(obs, panel, num_particles, generator)
        a = self._sample_side(obs, panel, k1, generator)
        b = self._sample_side(obs, panel.flipped(), num_particles - k1, generator)
        half = a.replace(
            types=torch.cat([a.types, b.types], 1),
            axis=torch.cat([a.axis, b.axis], 1),
            pivot=torch.cat([a.pivot, b.pivot], 1),
            log_weights=torch.cat([a.log_weights, b.log_weights], 1) + math.log(0.5),
        )
        sel = known[:, None]
        return Hypotheses.create(
            torch.where(sel, full.types, half.types),
            torch.where(sel[..., None], full.axis, half.axis),
            torch.where(sel[..., None], full.pivot, half.pivot),
            full.reference,
            torch.where(sel, full.log_weights, half.log_weights),
        )

    def _sample_side(
        self, obs: PartObservation, panel: Panel, k: int, generator: torch.Generator
    ) -> Hypotheses:
        cfg = self.config
        out_dtype = obs.part_points.dtype
        p = self.params(obs, panel)
        pan = _cast_panel(panel, torch.float32)
        # Types: stratified counts from the tempered, floored type proposal.
        log_p_type = torch.log(
            (1 - 3 * cfg.type_floor) * torch.softmax(p.type_logits, -1) + cfg.type_floor
        )
        q_type = _temper(p.type_logits, cfg.type_temperature).exp()
        f = cfg.min_type_fraction
        q_type = (1 - 3 * f) * q_type + f
        mass = q_type.clamp_min(1e-6)
        mass = mass / mass.sum(-1, keepdim=True)
        types, counts = allocate(mass, k)
        log_w = log_p_type.gather(1, types) - torch.log(
            counts.gather(1, types).to(torch.float32) / k
        )
        rev, lr_rev = _sample_mixture(p.rev_logits, p.rev_mean, p.rev_log_std, k, cfg, generator)
        pri, lr_pri = _sample_mixture(p.pri_logits, p.pri_mean, p.pri_log_std, k, cfg, generator)
        is_rev = types == JointType.REVOLUTE
        is_pri = types == JointType.PRISMATIC
        log_w = log_w + torch.where(is_rev, lr_rev, 0.0) + torch.where(is_pri, lr_pri, 0.0)
        ax_loc = torch.where(is_rev[..., None], rev[..., :3], pri)
        ax_loc = torch.where(
            is_rev[..., None] | is_pri[..., None], ax_loc, torch.tensor([0.0, 0.0, 1.0])
        )
        # A draw near the origin has no direction: fall back to the panel normal.
        bad = ax_loc.norm(dim=-1) < 1e-3
        ax_loc = torch.where(bad[..., None], torch.tensor([0.0, 0.0, 1.0]), ax_loc)
        piv_loc = rev[..., 3:] * _pivot_scale(pan)[:, None]
        axis = pan.to_world(ax_loc, direction=True)
        axis = axis / axis.norm(dim=-1, keepdim=True)
        pivot = pan.to_world(piv_loc)
        if not bool(torch.isfinite(log_w).all()):
            raise ValueError("learned prior produced non-finite weights (corrupted weights?)")
        return Hypotheses.create(
            types, axis.to(out_dtype), pivot.to(out_dtype), panel.reference, log_w.to(out_dtype)
        )

    # ----------------------------------------------------------------- checkpoints
    def save(self, path: str | Path, meta: dict | None = None) -> Path:
        """Write ``path`` (``.npz`` arrays) and ``path`` with ``.json`` (config, hash).

        Returns:
            The ``.npz`` path.
        """
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {k: v.detach().cpu().numpy() for k, v in self.model.state_dict().items()}
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        data = buf.getvalue()
        path.write_bytes(data)
        doc = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "num_features": NUM_FEATURES,
            "config": asdict(self.config),
            "arrays": {k: list(v.shape) for k, v in arrays.items()},
            "sha256": hashlib.sha256(data).hexdigest(),
            "meta": meta if meta is not None else self.meta,
        }
        path.with_suffix(".json").write_text(json.dumps(doc, indent=2) + "\n")
        return path

    @classmethod
    def load(cls, path: str | Path | None = None, **overrides) -> LearnedPrior:
        """Load a checkpoint (the shipped one when ``path`` is None).

        Args:
            path: the ``.npz`` file (its ``.json`` lies beside it).
            **overrides: sampling settings of ``LearnedPriorConfig`` to change (not the
                architecture).

        Raises:
            CheckpointError: missing files, a hash mismatch (corruption), a foreign format,
                or arrays that do not fit the architecture.
        """
        path = default_checkpoint() if path is None else Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        meta_path = path.with_suffix(".json")
        for p in (path, meta_path):
            if not p.is_file():
                raise CheckpointError(f"learned prior checkpoint file {p} does not exist")
        try:
            doc = json.loads(meta_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise CheckpointError(f"{meta_path} is not valid JSON: {e}") from e
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise CheckpointError(f"{meta_path} is not a {FORMAT} checkpoint")
        if doc.get("version") != FORMAT_VERSION or doc.get("num_features") != NUM_FEATURES:
            raise CheckpointError(
                f"{meta_path}: format version {doc.get('version')} with "
                f"{doc.get('num_features')} features; this code reads version "
                f"{FORMAT_VERSION} with {NUM_FEATURES} features (retrain with "
                "`hiddenkin prior train`)"
            )
        data = path.read_bytes()
        if hashlib.sha256(data).hexdigest() != doc.get("sha256"):
            raise CheckpointError(f"{path} is corrupted: its SHA-256 does not match {meta_path}")
        bad = set(overrides) & set(LearnedPriorConfig().architecture())
        if bad:
            raise ValueError(f"cannot override architecture fields {sorted(bad)} at load")
        try:
            cfg = LearnedPriorConfig(**{**doc["config"], **overrides})
        except TypeError as e:
            raise CheckpointError(f"{meta_path}: config does not fit: {e}") from e
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
                arrays = {k: torch.from_numpy(z[k].copy()) for k in z.files}
        except (ValueError, OSError, KeyError) as e:
            raise CheckpointError(f"{path} cannot be read as arrays: {e}") from e
        model = MixtureDensityNet(cfg)
        want = model.state_dict()
        if set(arrays) != set(want):
            raise CheckpointError(
                f"{path}: arrays {sorted(set(arrays) ^ set(want))} do not match the model"
            )
        for k, v in want.items():
            if tuple(arrays[k].shape) != tuple(v.shape):
                raise CheckpointError(
                    f"{path}: array {k!r} has shape {tuple(arrays[k].shape)}, "
                    f"the model needs {tuple(v.shape)}"
                )
            if not bool(torch.isfinite(arrays[k]).all()):
                raise CheckpointError(f"{path}: array {k!r} holds non-finite values")
        model.load_state_dict({k: v.to(want[k].dtype) for k, v in arrays.items()})
        return cls(model.eval(), cfg, dict(doc.get("meta", {})))


def _cast_panel(panel: Panel, dtype: torch.dtype) -> Panel:
    return Panel(
        *(
            t.to(dtype) if t.is_floating_point() else t
            for t in (
                panel.centre,
                panel.horizontal,
                panel.vertical,
                panel.normal,
                panel.half_extent,
                panel.reference,
                panel.outward_known,
                panel.thickness,
            )
        )
    )
