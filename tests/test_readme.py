"""The README's quickstart runs as written."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_quickstart_runs(tmp_path):
    """The quickstart, pasted into a file and run in a fresh folder within 60 s, prints
    every result it shows (no bare expression whose value only a REPL would echo)."""
    import ast
    import json
    import subprocess
    import sys

    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no python example"
    source = blocks[0]
    shown = [
        node.lineno
        for node in ast.parse(source).body
        if isinstance(node, ast.Expr)
        and not (
            isinstance(node.value, ast.Call)
            and isinstance(node.value.func, ast.Name)
            and node.value.func.id == "print"
        )
    ]
    assert not shown, f"quickstart lines {shown} show a result without print()"
    (tmp_path / "quickstart.py").write_text(source)
    # the file as pasted, run as a script; its globals are then checked
    harness = (
        "import json, runpy\n"
        "ns = runpy.run_path('quickstart.py', run_name='__main__')\n"
        "json.dump({'fk': ns['robot'].forward_kinematics([0, 0, 0]).tolist(),\n"
        "           'delta': float(ns['steering'].consistency(ns['phi']))},\n"
        "          open('checks.json', 'w'))\n"
    )
    p = subprocess.run(
        [sys.executable, "-c", harness],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 0, p.stderr
    prints = sum(
        isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "print"
        for n in ast.walk(ast.parse(source))
    )
    assert len(p.stdout.splitlines()) >= prints
    assert p.stdout.startswith("[0.25 0.   0.4 ]\n")
    checks = json.loads((tmp_path / "checks.json").read_text())
    assert checks["fk"] == [0.25, 0.0, 0.4]
    assert abs(checks["delta"]) < 1e-12


def test_readme_scenario_example_loads_and_runs(tmp_path):
    from cobot3d.scenario import load_scenario
    from cobot3d.sim import simulate

    block = re.findall(r"```toml\n(.*?)```", README.read_text(), flags=re.S)[0]
    path = tmp_path / "my-circle.toml"
    path.write_text(block.replace("duration_s = 12.0", "duration_s = 1.0"))
    sc = load_scenario(path)
    assert sc.name == "my-circle" and sc.simulation.controller == "general"
    assert simulate(sc.simulation).t.size == 1000


def test_shell_blocks_tagged_test_run_top_to_bottom(tmp_path):
    """Every ```sh test block of the README runs, line by line, in a fresh folder (with
    the shipped robots/ and scenarios/ beside it), each command within 60 s."""
    import os
    import subprocess
    import sys

    root = README.parent
    (tmp_path / "robots").symlink_to(root / "robots")
    (tmp_path / "scenarios").symlink_to(root / "scenarios")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    blocks = re.findall(r"```sh test\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no runnable shell block"
    for block in blocks:
        for line in block.splitlines():
            cmd = line.split("  #")[0].strip()
            if not cmd:
                continue
            p = subprocess.run(
                ["bash", "-c", cmd],
                cwd=tmp_path,
                env=env,
                capture_output=True,
                text=True,
                timeout=60,
            )
            assert p.returncode == 0, (cmd, p.stdout, p.stderr)
    assert (tmp_path / "out" / "report.md").exists()
    assert (tmp_path / "out" / "kinematics.md").exists()  # beside the report, not over it
    assert "thesis-6.3" in (tmp_path / "out" / "report.md").read_text()
