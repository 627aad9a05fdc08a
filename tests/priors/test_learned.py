"""The learned prior: shipped checkpoint, accuracy on training objects, checkpoint I/O."""

import json
import math
import shutil

import numpy as np
import pytest
import torch

from hiddenkin.articulation.joints import JointType
from hiddenkin.priors.learned import (
    CheckpointError,
    LearnedPrior,
    LearnedPriorConfig,
    default_checkpoint,
)


@pytest.fixture(scope="module")
def shipped() -> LearnedPrior:
    return LearnedPrior.load()


@pytest.fixture(scope="module")
def train_batch():
    from hiddenkin.priors.data import load_objects, observe_objects

    objs = load_objects("train_door", 4) + load_objects("train_drawer", 4)
    return observe_objects(objs, views=1, seed=0)


def test_shipped_checkpoint_is_small_and_loads(shipped):
    path = default_checkpoint()
    assert path.stat().st_size < 2 * 1024 * 1024
    assert shipped.meta.get("num_train", 0) > 500
    assert isinstance(shipped.config, LearnedPriorConfig)


def test_true_type_at_map_and_a_particle_near_the_axis(shipped, train_batch):
    b = train_batch
    h = shipped.sample(b.obs, 200, torch.Generator().manual_seed(0))
    tp = h.type_probs()
    right = tp.argmax(-1) == b.types
    # A handful of training objects: all typed right.
    assert bool(right.all())
    cos = (h.axis * b.axis[:, None]).sum(-1)
    near = (h.types == b.types[:, None]) & (cos > math.cos(math.radians(10.0)))
    assert bool(near.any(-1).all())


def test_keeps_particles_on_every_type(shipped, train_batch):
    h = shipped.sample(train_batch.obs, 100, torch.Generator().manual_seed(0))
    counts = torch.stack([(h.types == t).sum(-1) for t in JointType], -1)
    assert bool((counts >= 10).all())  # min_type_fraction = 0.1 of K = 100


def test_round_trip_gives_identical_samples(tmp_path, shipped, train_batch):
    p = shipped.save(tmp_path / "copy.npz")
    again = LearnedPrior.load(p)
    a = shipped.sample(train_batch.obs, 64, torch.Generator().manual_seed(3))
    b = again.sample(train_batch.obs, 64, torch.Generator().manual_seed(3))
    for f in ("types", "axis", "pivot", "log_weights"):
        assert torch.equal(getattr(a, f), getattr(b, f))


def _copy(tmp_path):
    src = default_checkpoint()
    dst = tmp_path / "ck.npz"
    shutil.copy(src, dst)
    shutil.copy(src.with_suffix(".json"), dst.with_suffix(".json"))
    return dst


def test_corrupted_checkpoint_is_refused(tmp_path):
    dst = _copy(tmp_path)
    data = bytearray(dst.read_bytes())
    data[len(data) // 2] ^= 0xFF
    dst.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="corrupted"):
        LearnedPrior.load(dst)


def test_truncated_checkpoint_is_refused(tmp_path):
    dst = _copy(tmp_path)
    dst.write_bytes(dst.read_bytes()[:100])
    with pytest.raises(CheckpointError):
        LearnedPrior.load(dst)


def test_mismatched_architecture_is_refused(tmp_path):
    dst = _copy(tmp_path)
    doc = json.loads(dst.with_suffix(".json").read_text())
    doc["config"]["hidden"] = doc["config"]["hidden"] // 2
    dst.with_suffix(".json").write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match="shape"):
        LearnedPrior.load(dst)


def test_foreign_or_missing_files_are_refused(tmp_path):
    dst = _copy(tmp_path)
    doc = json.loads(dst.with_suffix(".json").read_text())
    doc["num_features"] = 3
    dst.with_suffix(".json").write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match="features"):
        LearnedPrior.load(dst)
    dst.with_suffix(".json").write_text("{not json")
    with pytest.raises(CheckpointError, match="JSON"):
        LearnedPrior.load(dst)
    with pytest.raises(CheckpointError, match="does not exist"):
        LearnedPrior.load(tmp_path / "nothing.npz")


def test_non_finite_arrays_are_refused(tmp_path, shipped):
    bad = LearnedPrior.untrained(shipped.config)
    with torch.no_grad():
        next(bad.model.parameters()).fill_(float("nan"))
    p = bad.save(tmp_path / "nan.npz")
    with pytest.raises(CheckpointError, match="non-finite"):
        LearnedPrior.load(p)


def test_sampling_overrides_but_not_architecture():
    p = LearnedPrior.load(min_type_fraction=0.2)
    assert p.config.min_type_fraction == 0.2
    with pytest.raises(ValueError, match="architecture"):
        LearnedPrior.load(hidden=8)


def test_no_pickles_in_the_checkpoint():
    with np.load(default_checkpoint(), allow_pickle=False) as z:
        assert all(z[k].dtype != object for k in z.files)


@pytest.mark.slow
def test_retrain_fits_its_training_objects(tmp_path):
    from hiddenkin.priors.data import load_objects, observe_objects
    from hiddenkin.priors.train import TrainConfig, train_learned_prior

    cfg = TrainConfig(
        epochs=150, limit=12, views=3, batch_size=64, model=LearnedPriorConfig(hidden=64)
    )
    res = train_learned_prior(cfg, progress=False)
    assert res.history[-1]["train_nll"] < res.history[0]["train_nll"] - 5
    objs = load_objects("train_door", 12) + load_objects("train_drawer", 12)
    b = observe_objects(objs, views=1, seed=0)
    h = res.prior.sample(b.obs, 200, torch.Generator().manual_seed(0))
    acc = (h.type_probs().argmax(-1) == b.types).float().mean().item()
    assert acc > 0.8
