"""NaN-aware Box membership and the lazy object pool."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hiddenkin.envs.pool import ObjectPool, make_pool
from hiddenkin.envs.spaces import NanBox

box = NanBox(-1.0, 1.0, (4, 3), np.float32)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float32, (4, 3), elements=st.floats(-2, 2, width=32)), arrays(np.bool_, (4, 3)))
def test_nanbox_ignores_nan_and_checks_the_rest(x, hide):
    y = x.copy()
    y[hide] = np.nan
    seen = ~hide
    expect = bool(np.all(np.abs(x[seen]) <= 1.0))
    assert box.contains(y) == expect


def test_nanbox_rejects_wrong_shape_and_dtype():
    assert not box.contains(np.zeros((3, 3), np.float32))
    assert not box.contains(np.zeros((4, 3), np.float64))
    assert box.contains(np.full((4, 3), np.nan, np.float32))


def test_pool_is_lazy_and_indexed():
    calls = []

    def loader(i):
        def f():
            calls.append(i)
            from hiddenkin.sim.demo_objects import simple_cabinet

            return simple_cabinet("door", name=f"c{i}")

        return f

    pool = ObjectPool([loader(0), loader(1)], ["a", "b"])
    assert len(pool) == 2 and calls == []
    assert pool[1].name == "c1" and pool[1].name == "c1" and calls == [1]
    with pytest.raises(IndexError, match="outside the pool"):
        pool[2]
    with pytest.raises(ValueError, match="at least one"):
        ObjectPool([], [])


def test_make_pool_limits_each_split():
    pool = make_pool(("train_door", "train_drawer"), None, 3)
    assert len(pool) == 6
    assert [pool[i].kind for i in range(6)] == ["door"] * 3 + ["drawer"] * 3
    assert make_pool(("train_door",), None, 3) is make_pool(("train_door",), None, 3)


def test_a_split_named_twice_is_drawn_twice_as_often():
    once = make_pool(("train_door", "train_drawer"), None, 2)
    twice = make_pool(("train_door", "train_drawer", "train_drawer"), None, 2)
    assert len(twice) == len(once) + 2
    assert twice[4].mjcf == twice[2].mjcf
    assert sum(twice[i].kind == "drawer" for i in range(len(twice))) == 4
