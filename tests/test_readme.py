"""The README's Python example runs and finds the joint."""

import re
from pathlib import Path

import numpy as np


def test_readme_example_runs():
    text = (Path(__file__).parents[1] / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    est, joint = scope["est"], scope["joint"]
    assert int(est.type[0]) == int(joint.type)
    axis = est.axis[0].double().numpy()
    assert abs(float(np.dot(axis, joint.axis))) > np.cos(np.radians(2))
    assert scope["flow"].shape == (1, 300, 3)
