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


def test_readme_scenario_example_loads_and_runs(tmp_path):
    from cobot3d.scenario import load_scenario
    from cobot3d.sim import simulate

    block = re.findall(r"```toml\n(.*?)```", README.read_text(), flags=re.S)[0]
    path = tmp_path / "my-circle.toml"
    path.write_text(block.replace("duration_s = 12.0", "duration_s = 1.0"))
    sc = load_scenario(path)
    assert sc.name == "my-circle" and sc.simulation.controller == "general"
    assert simulate(sc.simulation).t.size == 1000
