"""Every registered prior honours the Prior protocol."""

import pytest
import torch

from hiddenkin.articulation.joints import JointType
from hiddenkin.priors import PRIORS, PartObservation, Prior, get_prior
from hiddenkin.priors.synthetic import synthetic_part


def _batch(**kw) -> PartObservation:
    parts = [
        synthetic_part("door", "left", seed=0, **kw),
        synthetic_part("drawer", seed=1, **kw),
        synthetic_part("door", "top", seed=2, **kw),
    ]

    def cat(f):
        if getattr(parts[0].obs, f) is None:
            return None
        return torch.cat([getattr(p.obs, f) for p in parts])

    pp = [p.obs.part_points for p in parts]
    n = min(x.shape[1] for x in pp)
    return PartObservation(
        torch.cat([x[:, :n] for x in pp]),
        cat("object_points"),
        cat("handle_pos"),
        cat("handle_dir"),
    )


@pytest.fixture(scope="module", params=PRIORS)
def prior(request) -> Prior:
    return get_prior(request.param)


@pytest.mark.parametrize("cues", ["all", "no_object", "none"])
def test_shapes_weights_and_canonical_pivots(prior, cues):
    kw = {
        "all": {},
        "no_object": {"with_object": False},
        "none": {"with_object": False, "with_handle": False},
    }[cues]
    obs = _batch(**kw)
    k = 64
    h = prior.sample(obs, k, torch.Generator().manual_seed(0))
    assert isinstance(prior, Prior)
    assert h.types.shape == (3, k) and h.axis.shape == (3, k, 3) and h.pivot.shape == (3, k, 3)
    assert h.types.dtype == torch.int64
    assert bool(((h.types >= 0) & (h.types <= 2)).all())
    assert torch.allclose(torch.logsumexp(h.log_weights, -1), torch.zeros(3), atol=1e-5)
    assert torch.allclose(h.axis.norm(dim=-1), torch.ones(3, k), atol=1e-5)
    assert bool(torch.isfinite(h.pivot).all())
    rev = h.types == JointType.REVOLUTE
    off = ((h.pivot - h.reference[:, None]) * h.axis).sum(-1)
    assert bool((off[rev].abs() < 1e-4).all())
    assert torch.allclose(h.pivot[~rev], h.reference[:, None].expand(-1, k, -1)[~rev])
    # Every type keeps particles and mass.
    for t in JointType:
        assert bool((h.types == t).any(-1).all())
    assert bool((h.type_probs() > 0).all())


def test_deterministic_under_a_seeded_generator(prior):
    obs = _batch()
    a = prior.sample(obs, 50, torch.Generator().manual_seed(7))
    b = prior.sample(obs, 50, torch.Generator().manual_seed(7))
    c = prior.sample(obs, 50, torch.Generator().manual_seed(8))
    for f in ("types", "axis", "pivot", "log_weights"):
        assert torch.equal(getattr(a, f), getattr(b, f))
    assert not torch.equal(a.axis, c.axis)


def test_float64_input(prior):
    obs = _batch()
    obs64 = PartObservation(
        *(
            None if t is None else t.double()
            for t in (obs.part_points, obs.object_points, obs.handle_pos, obs.handle_dir)
        )
    )
    h = prior.sample(obs64, 30, torch.Generator().manual_seed(0))
    assert h.axis.dtype == torch.float64


def test_nan_rows_are_ignored(prior):
    obs = _batch()
    pp = obs.part_points.clone()
    pp[:, ::5] = float("nan")
    h = prior.sample(
        PartObservation(pp, obs.object_points, obs.handle_pos, obs.handle_dir),
        40,
        torch.Generator().manual_seed(0),
    )
    assert bool(torch.isfinite(h.axis).all() & torch.isfinite(h.log_weights).all())


@pytest.mark.parametrize("n_finite", [0, 2])
def test_too_few_points_raise(n_finite):
    pts = torch.full((1, 10, 3), float("nan"))
    pts[0, :n_finite] = torch.randn(n_finite, 3)
    with pytest.raises(ValueError, match="at least 3"):
        PartObservation(pts)


@pytest.mark.parametrize("name", ["geometric", "learned"])
def test_too_few_particles_raise(name):
    with pytest.raises(ValueError, match="num_particles"):
        get_prior(name).sample(_batch(), 2, torch.Generator().manual_seed(0))


def test_unknown_prior_lists_choices():
    with pytest.raises(ValueError, match="uniform, geometric, learned"):
        get_prior("nap")


def test_inference_does_not_import_mujoco():
    import subprocess
    import sys

    code = (
        "import sys, torch; from hiddenkin.priors import get_prior; "
        "from hiddenkin.priors.synthetic import synthetic_part; "
        "o = synthetic_part('door').obs; "
        "[get_prior(n).sample(o, 30, torch.Generator().manual_seed(0)) "
        "for n in ('uniform', 'geometric', 'learned')]; "
        "assert 'mujoco' not in sys.modules, 'mujoco was imported'"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("name", ["geometric", "learned"])
def test_missing_handle_direction_rows(name):
    obs = _batch()
    hd = obs.handle_dir.clone()
    hd[0] = float("nan")  # a knob: no long direction
    hd[1] = 0.0
    h = get_prior(name).sample(
        PartObservation(obs.part_points, obs.object_points, obs.handle_pos, hd),
        40,
        torch.Generator().manual_seed(0),
    )
    assert bool(torch.isfinite(h.log_weights).all() & torch.isfinite(h.axis).all())


def test_get_prior_learned_with_a_path():
    from hiddenkin.priors.learned import default_checkpoint

    p = get_prior("learned", path=default_checkpoint(), min_type_fraction=0.2)
    assert p.config.min_type_fraction == 0.2
