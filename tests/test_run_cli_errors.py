"""Bad input to the runtime's commands: one clear message, exit 2, nothing written."""

import subprocess
import sys

import pytest

CLI = [sys.executable, "-m", "cobot3d"]


@pytest.fixture(scope="module")
def a_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "r.arrow"
    p = subprocess.run(
        [*CLI, "run", "thesis-6.4", "--duration", "0.3", "--log", str(path), "--quiet"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    return path


CASES = [
    (["run", "thesis-6.3", "--log", "{tmp}/x.txt"], "name it *.arrow"),
    (["run", "thesis-6.3", "--log", "{tmp}"], "is a directory"),
    (["run", "thesis-6.3", "--log", "{tmp}/no/x.arrow"], "does not exist"),
    (["run", "thesis-6.3", "--log", "{log}"], "exists (give --overwrite"),
    (["run", "thesis-6.3", "--duration", "0", "--log", "{tmp}/a.arrow"], "--duration 0.0"),
    (["run", "thesis-6.3", "--duration", "nan", "--log", "{tmp}/a.arrow"], "finite number"),
    (["run", "thesis-6.3", "--io", "tcp://x:1", "--log", "{tmp}/a.arrow"], "must be 'sim'"),
    (["run", "thesis-6.3", "--io", "udp://x", "--log", "{tmp}/a.arrow"], "udp://HOST:PORT"),
    (
        ["run", "thesis-6.3", "--telemetry", "udp://8.8.8.8:5000", "--log", "{tmp}/a.arrow"],
        "cannot listen there",
    ),
    (["run", "no-such-scenario", "--log", "{tmp}/a.arrow"], "no scenario named"),
    (["run", "thesis-6.3", "--accept-push", "--log", "{tmp}/a.arrow"], "and no --telemetry"),
    (
        [
            "run",
            "thesis-6.3",
            "--accept-push",
            "--io",
            "udp://127.0.0.1:9",
            "--telemetry",
            "udp://127.0.0.1:0",
            "--log",
            "{tmp}/a.arrow",
        ],
        "--accept-push: only with --telemetry udp://HOST:PORT and --io sim",
    ),
    (["run", "thesis-6.3", "--duration", "1e12", "--log", "{tmp}/a.arrow"], "GB of log on disk"),
    (["reproduce", "line", "--set", "run.duration_s=1e9", "--out", "{tmp}"], "rows need about"),
    (["plant", "--listen", "999.1.1.1:5000"], "cannot listen there"),
    (["plant", "--listen", "localhost"], "must be HOST:PORT"),
    (["plant", "--command-timeout-s", "-1"], "must be in (0, 10] s"),
    (["log", "info", "{tmp}/missing.arrow"], "no such file"),
    (["log", "info", "{tmp}"], "not a file"),
    (["log", "export", "{log}", "--to", "npz", "--out", "/dev/null"], "not a regular file"),
    (["log", "export", "{log}", "--to", "npz", "--out", "{log}"], "must end in .npz"),
    (["log", "export", "{log}", "--to", "xyz"], "xyz"),
    (["log", "export", "{log}", "--to", "csv", "--out", "{log}/x.csv"], "is not a folder"),
]


@pytest.mark.parametrize(("args", "words"), CASES)
def test_bad_input_is_one_clear_message(tmp_path, a_log, args, words):
    args = [a.format(tmp=tmp_path, log=a_log) for a in args]
    before = sorted(p.name for p in tmp_path.iterdir())
    p = subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, (args, p.stdout, p.stderr)
    assert words in " ".join((p.stderr + p.stdout).split()), p.stderr
    assert "Traceback" not in p.stderr
    assert sorted(q.name for q in tmp_path.iterdir()) == before  # nothing written
