"""The viewer in a real browser: headless Chromium (Debian's, through Playwright).

Setup installs Debian's ``chromium`` when it is missing (as root: ``apt-get update &&
apt-get install -y chromium``; Playwright's own browser download is not reachable here).
The test starts the viewer on 127.0.0.1 at a free port with the thesis-6.3 scenario (the
handle put on the circle), opens it, checks that the scene loaded (the bodies' nodes in
viser's scene tree, no console errors), drags the handle's gizmo once with the mouse,
then moves the drag target through the viewer's API for the quantitative check (the
handle goes along the guide, the sphere turns) and saves a screenshot (the test's
tmp folder; also to ``$COBOT3D_VIEWER_SCREENSHOT`` when set — docs/img/viewer.png is
made that way).
"""

import math
import os
import shutil
import socket
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("viser")
sync_api = pytest.importorskip("playwright.sync_api")

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"]
ON_PATH = {  # thesis-6.3's circle passes here; guidance as the viewer's when pushing
    "start.position_mm": [300.0, 0.0, 400.0],
    "controller.direction": "follow",
    "controller.path_parameter": "safeguarded",
}
NODES = ("sphere", "wheel_1", "wheel_2", "wheel_3", "link_1", "link_2", "handle", "guide")


def _ensure_chromium():
    if Path(CHROMIUM).exists():
        return
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        pytest.fail(f"{CHROMIUM} is missing and cannot be installed here (apt-get as root)")
    for cmd in (["apt-get", "update"], ["apt-get", "install", "-y", "chromium"]):
        subprocess.run(
            cmd,
            check=True,
            timeout=1200,
            stdout=subprocess.DEVNULL,
            env={**os.environ, "DEBIAN_FRONTEND": "noninteractive"},
        )
    assert Path(CHROMIUM).exists()


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _quat_matrix(wxyz):
    w, x, y, z = wxyz
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _project(camera, point, width, height):
    """Pixel of a world point: viser's camera is OpenCV-like (z forward, y down) with
    P_world = R p_camera + t, its fov vertical."""
    R = _quat_matrix(camera.wxyz)
    p = R.T @ (np.asarray(point) - np.asarray(camera.position))
    f = 0.5 * height / math.tan(0.5 * camera.fov)
    return 0.5 * width + f * p[0] / p[2], 0.5 * height + f * p[1] / p[2]


@pytest.fixture
def viewer():
    from cobot3d.scenario import load_scenario
    from cobot3d.types import Mode
    from cobot3d.view.app import Viewer
    from cobot3d.view.modes import guide_of, mode_names, viewer_modes
    from cobot3d.view.sources import SimSource

    sc = load_scenario("thesis-6.3", ON_PATH)
    specs = viewer_modes(sc.simulation)
    src = SimSource("thesis-6.3", ON_PATH, push=True, operator=False, modes=mode_names(specs))
    src.start()
    v = Viewer(
        src,
        sc.simulation.robot.params,
        path=sc.simulation.path,
        port=_free_port(),
        push=True,
        title="cobot3d — thesis-6.3",
        mode_guides={int(Mode[x.mode.upper()]): guide_of(x) for x in specs},
    )
    stop = threading.Event()
    th = threading.Thread(target=v.run, args=(stop,), daemon=True)
    th.start()
    yield v, sc.simulation.path
    stop.set()
    th.join(5)
    v.close()


def _wait(cond, timeout, what, detail=None):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        got = cond()
        if got:
            return got
        time.sleep(0.05)
    pytest.fail(f"timed out waiting for {what}" + (f" ({detail()})" if detail else ""))


def _click_until(page, name, cond, what, tries=4):
    """Click the button ``name`` until ``cond()`` (a click can fall on a closing
    dropdown or a re-rendered panel on a loaded machine)."""
    for _ in range(tries):
        page.get_by_role("button", name=name).click()
        end = time.monotonic() + 5.0
        while time.monotonic() < end:
            if cond():
                return
            time.sleep(0.05)
    pytest.fail(f"{tries} clicks on {name!r}: never {what}")


def _drag_gizmo_with_the_mouse(page, v, width, height):
    """Grab the gizmo's arrows at their projected screen position and drag; True once
    the viewer saw a gesture."""
    cam = next(iter(v.server.get_clients().values())).camera
    look = _project(cam, cam.look_at, width, height)
    assert look == pytest.approx((width / 2, height / 2), abs=2.0)  # the projection is right
    p = np.array(v.scene.gizmo.position, dtype=float)
    scale = 0.10
    for axis in (1, 0, 2):
        for frac in (0.75, 0.65, 0.85, 0.55, 0.95, 0.45):
            q = p.copy()
            q[axis] += frac * scale
            x, y = _project(cam, q, width, height)
            page.mouse.move(x, y)
            page.mouse.down()
            for k in range(1, 11):
                page.mouse.move(x + 4 * k, y - 2 * k)
                time.sleep(0.03)
            page.mouse.up()
            time.sleep(0.3)
            if v.drags:
                return True
    return False


def test_the_viewer_in_a_real_browser(viewer, tmp_path):
    _ensure_chromium()
    v, path = viewer
    width, height = 1280, 800
    console = []
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = browser.new_page(viewport={"width": width, "height": height})
            page.on("console", lambda m: console.append((m.type, m.text)))
            page.on("pageerror", lambda e: console.append(("pageerror", str(e))))
            page.goto(f"http://127.0.0.1:{v.port}/")
            page.wait_for_selector("canvas", timeout=30_000)
            _wait(lambda: v.server.get_clients(), 30, "the browser to connect")
            _wait(lambda: v.frames > 10, 30, "the scene to update")
            time.sleep(2.0)  # let the client render

            # the scene loaded: viser's scene tree lists the bodies' nodes
            page.locator("svg.tabler-icon-adjustments").first.click()
            page.get_by_text("Scene tree").wait_for(timeout=10_000)
            for name in NODES:
                assert page.get_by_text(f"/{name}", exact=True).count() >= 1, f"no node {name}"
            page.locator("svg.tabler-icon-arrow-back").first.click()

            # drag the handle's gizmo once with the mouse
            assert _drag_gizmo_with_the_mouse(page, v, width, height), "the drag never began"
            _wait(lambda: v.drag_target is None, 5, "the release")  # let go on release

            # the quantitative check, through the viewer's API
            time.sleep(0.5)
            f0 = v.frame()
            s0 = f0["path_parameter_m"]
            ev = path.evaluate(s0 + 0.04)
            target = (float(ev[0]), float(ev[1]), float(ev[2]))
            v.set_drag_target(target)
            f1 = _wait(
                lambda: (
                    v.frame() if math.dist(v.frame()["position_true_m"], target) < 5e-3 else None
                ),
                60,
                "the handle to reach the drag target",
            )
            from cobot3d.kinematics.poses import rotation_angle, sphere_rotation

            assert f1["path_parameter_m"] - s0 > 0.03, "the handle did not go along the guide"
            assert f1["guide_error_m"] < 3e-3
            turned = rotation_angle(
                sphere_rotation(f0["theta_rad"], 1.0), sphere_rotation(f1["theta_rad"], 1.0)
            )
            assert turned > math.radians(2.0), "the sphere did not turn"

            # the panel switches the mode: lock (the wheels brake), then back to the path
            from cobot3d.types import Mode

            for name, mode in (("lock", Mode.LOCK), ("path", Mode.PATH)):
                page.locator("input.mantine-Select-input:visible").first.click()
                page.get_by_role("option", name=name, exact=True).click()
                _wait(lambda m=mode: v.frame()["mode"] == m, 20, f"the {name} mode")

            # pull 80 mm outward across the guide: the handle goes back along the guide to
            # its nearest point and stays on the guide; the person's pull shows
            ev = path.evaluate(0.0)  # (300, 0, 400) mm: the pull points along +x, in view
            k = np.array(ev[6:9])
            out = -k / np.linalg.norm(k)  # away from the circle's centre
            v.set_drag_target(tuple(float(c) for c in np.array(ev[:3]) + 0.08 * out))
            close = page.locator("button.mantine-Notification-closeButton")
            if close.count():
                close.first.click()
            # it settles at the guide's point nearest the target (s = 0) on the guide; on a
            # loaded machine the real-time simulation runs behind, so wait for it
            t_pull = v.frame()["t_s"]

            def settled():
                f = v.frame()
                sp = f["path_parameter_m"]
                ok = min(sp, path.length - sp) < 5e-3 and f["guide_error_m"] < 3e-3
                return f if ok else None

            def where():
                f = v.frame()
                return (
                    f"{f['t_s'] - t_pull:.1f} s simulated after the pull: s = "
                    f"{f['path_parameter_m'] * 1e3:.1f} mm of {path.length * 1e3:.0f}, guide "
                    f"error {f['guide_error_m'] * 1e3:.2f} mm"
                )

            f2 = _wait(
                settled,
                120,
                "pulled across, the handle to settle on the guide at its nearest point",
                where,
            )
            assert np.linalg.norm(f2["handle_force_n"]) > 15.0  # the pull, felt at the handle
            shot = tmp_path / "viewer.png"
            page.screenshot(path=str(shot))
            assert shot.stat().st_size > 20_000
            extra = os.environ.get("COBOT3D_VIEWER_SCREENSHOT")
            if extra:
                shutil.copyfile(shot, extra)
        finally:
            browser.close()
    errors = [c for c in console if c[0] in ("error", "pageerror")]
    assert not errors, errors


def test_the_replay_timeline_in_a_real_browser(tmp_path):
    """Play, pause and the speed from the panel move the replay's time as they should."""
    _ensure_chromium()
    from cobot3d.record.stream import ArrowStreamRecorder
    from cobot3d.scenario import load_scenario
    from cobot3d.sim.runner import simulate
    from cobot3d.view.app import Viewer
    from cobot3d.view.sources import LogSource

    log = tmp_path / "run.arrow"
    sc = load_scenario("thesis-6.3", {"run.duration_s": 12.0})
    simulate(sc.simulation, recorder=ArrowStreamRecorder(log), meta=sc.meta)
    src = LogSource(log)
    v = Viewer(src, sc.simulation.robot.params, path=sc.simulation.path, port=_free_port())
    stop = threading.Event()
    th = threading.Thread(target=v.run, args=(stop,), daemon=True)
    th.start()
    console = []
    try:
        with sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            try:
                page = browser.new_page(viewport={"width": 1280, "height": 800})
                page.on("console", lambda m: console.append((m.type, m.text)))
                page.on("pageerror", lambda e: console.append(("pageerror", str(e))))
                page.goto(f"http://127.0.0.1:{v.port}/")
                _wait(lambda: v.server.get_clients(), 30, "the browser to connect")
                _click_until(page, "Play", lambda: v._playing, "playing")
                _wait(lambda: v.time > src.t0 + 0.5, 20, "the replay to play")
                _click_until(page, "Pause", lambda: not v._playing, "paused")
                time.sleep(0.3)
                t = v.time
                time.sleep(0.8)
                assert v.time == t, "paused, the time moved"
                page.locator("input.mantine-Select-input:visible").first.click()
                page.get_by_role("option", name="4×", exact=True).click()
                _wait(lambda: v._speed == 4.0, 10, "the speed")
                _click_until(page, "Play", lambda: v._playing, "playing")
                t, wall = v.time, time.monotonic()  # from when it plays (a click may repeat)
                _wait(lambda: v.time > t + 2.0, 20, "the replay at 4×")
                rate = (v.time - t) / (time.monotonic() - wall)
                assert rate > 2.0, f"at 4× the replay ran at {rate:.1f}× (loaded machine?)"
                _click_until(page, "Pause", lambda: not v._playing, "paused")
                box = page.locator("input.mantine-NumberInput-input:visible").first
                box.fill("3.5")  # scrub: the slider's number field
                box.press("Enter")
                _wait(lambda: abs(v.time - 3.5) < 0.02, 10, "the scrub to 3.5 s")
                v.step()
                assert v.frame()["t_s"] == pytest.approx(3.5, abs=0.02)
                page.screenshot(path=str(tmp_path / "replay.png"))
            finally:
                browser.close()
    finally:
        stop.set()
        th.join(5)
        v.close()
    errors = [c for c in console if c[0] in ("error", "pageerror")]
    assert not errors, errors
