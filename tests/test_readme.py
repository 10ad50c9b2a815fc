"""The README's quickstart runs as written."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_quickstart_runs():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no python example"
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)
    assert namespace["robot"].forward_kinematics([0, 0, 0]).tolist() == [0.25, 0.0, 0.4]
    assert abs(float(namespace["steering"].consistency(namespace["phi"]))) < 1e-12
