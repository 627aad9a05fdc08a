"""The manipulation table's row names."""

import pytest

from hiddenkin.eval import rows


def test_a_variant_is_a_learned_row_with_a_name():
    rows.check_row("ours@ppo-dq")
    for bad in ("wang@x", "ours@a b", "ours@"):
        with pytest.raises(ValueError, match="bad row"):
            rows.check_row(bad)
    with pytest.raises(ValueError, match="unknown method"):
        rows.check_row("nope@x")
    assert rows.base_method("ours@ppo-dq") == "ours" and rows.is_learned("ours@ppo-dq")
    assert not rows.is_learned("flow-following")
    assert rows.label("nap-wo-post@long") == "NAP w/o post. [long]"


def test_the_flow_following_row_runs_the_harness_method_ours():
    assert rows.harness_method("flow-following") == "ours"
    assert {rows.harness_method(r) for r in rows.SCRIPTED} == {
        "expert",
        "ours",
        "wang",
        "hsaur",
        "akm",
    }
    with pytest.raises(ValueError, match="not a non-learned row"):
        rows.harness_method("ours")
