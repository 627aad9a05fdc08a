"""Stratified allocation of particles to mixture components."""

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from hiddenkin.priors.particles import allocate, first_of_component


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(0.0, 1.0), min_size=2, max_size=8).filter(lambda m: sum(m) > 1e-3),
    st.integers(8, 300),
)
def test_allocate_counts(mass, k):
    m = torch.tensor([mass], dtype=torch.float64)
    m = m / m.sum()
    comp, counts = allocate(m, k)
    assert int(counts.sum()) == k
    assert bool((counts[m > 0] >= 1).all())
    assert bool((counts[m == 0] == 0).all())
    # Slots are contiguous and agree with the counts.
    assert torch.equal(torch.bincount(comp[0], minlength=m.shape[1]), counts[0])
    assert bool((comp[0, 1:] >= comp[0, :-1]).all())
    # Counts follow the mass within the one slot per component and rounding.
    assert bool(((counts - m * k).abs() <= m.shape[1] + 1).all())
    assert int(first_of_component(comp).sum()) == int((counts > 0).sum())


def test_allocate_too_few_particles():
    import pytest

    with pytest.raises(ValueError, match="fewer"):
        allocate(torch.full((1, 5), 0.2), 3)
