"""The wheel works outside the checkout: build it, install it into a fresh venv, run
every command from a folder that is not the repository.

Steps (each fails the run with the command's output):

1. ``pip wheel --no-deps`` the checkout; the wheel must carry ``app/_data/arm_models``
   and ``app/_data/static`` (copied from the top-level folders by ``setup.py``).
2. A new venv (no access to the checkout or the CI venv) gets the wheel and its
   declared dependencies from the index: a missing dependency fails here.
3. From an empty temporary folder: ``dpcc experiment`` (maze, 1 TPC + 1 DPCC circuit,
   with figures), ``dpcc serve`` until ``/api/health`` answers and the input page and
   the dashboard are served, then SIGTERM (must exit 0 and close its recording), then
   ``dpcc replay`` and ``dpcc export`` of the session it recorded.

Usage: ``python3 .ci/wheel_smoke.py`` (about 60 s on a quiet 2-core VM, most of it installing the
dependencies into the new venv; pip's cache makes a second run faster).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HEALTH_TIMEOUT_S = 120.0  # serve answers in ~2.5 s on a quiet VM, ~20 s on a loaded one
STOP_TIMEOUT_S = 30.0


def run(cmd: list[str], cwd: Path, **kw: object) -> subprocess.CompletedProcess[str]:
    """Run ``cmd`` in ``cwd``; on failure print its output and exit 1."""
    t0 = time.monotonic()
    proc = subprocess.run(cmd, cwd=cwd, text=True, capture_output=True, **kw)  # type: ignore[call-overload]
    print(f"  {time.monotonic() - t0:5.1f} s  {' '.join(str(c) for c in cmd[:4])} ...", flush=True)
    if proc.returncode != 0:
        sys.exit(f"FAILED ({proc.returncode}): {cmd}\n--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}")
    return proc


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


_DIRECT = urllib.request.build_opener(urllib.request.ProxyHandler({}))  # loopback: never via a proxy


def get(url: str) -> tuple[int, bytes]:
    try:
        with _DIRECT.open(url, timeout=5) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


def check_wheel(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    for needed in ("app/_data/arm_models/bento_arm/calibration.json",
                   "app/_data/arm_models/bento_arm/bento_arm.urdf",
                   "app/_data/static/index.html", "app/tasks/layouts/maze.json"):
        if needed not in names:
            sys.exit(f"FAILED: {wheel.name} lacks {needed}")


def serve_until_healthy(dpcc: Path, work: Path, env: dict[str, str]) -> None:
    """``dpcc serve`` on free ports: health, input page and dashboard answer; SIGTERM exits 0."""
    api_port, viser_port = free_port(), free_port()
    log = (work / "serve.log").open("w")
    t0 = time.monotonic()
    proc = subprocess.Popen([str(dpcc), "serve", "--api-port", str(api_port), "--viser-port", str(viser_port)],
                            cwd=work, env=env, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{api_port}"
    try:
        while True:
            if proc.poll() is not None:
                sys.exit(f"FAILED: serve exited with {proc.returncode}\n{(work / 'serve.log').read_text()}")
            try:
                status, body = get(f"{base}/api/health")
                if status == 200:
                    break
            except OSError:
                pass
            if time.monotonic() - t0 > HEALTH_TIMEOUT_S:
                sys.exit(f"FAILED: /api/health did not answer in {HEALTH_TIMEOUT_S:.0f} s\n"
                         f"{(work / 'serve.log').read_text()}")
            time.sleep(0.2)
        print(f"  {time.monotonic() - t0:5.1f} s  serve: /api/health {json.loads(body)}", flush=True)
        status, page = get(f"{base}/static/index.html")
        if status != 200 or b"<html" not in page.lower():
            sys.exit(f"FAILED: input page: {status} {page[:200]!r}")
        status, page = get(f"http://127.0.0.1:{viser_port}/")
        if status != 200:
            sys.exit(f"FAILED: dashboard: {status}")
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            code = proc.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            code = None
        log.close()
    if code != 0:
        sys.exit(f"FAILED: serve after SIGTERM exited with {code}\n{(work / 'serve.log').read_text()}")
    print(f"  {time.monotonic() - t0:5.1f} s  serve: stopped by SIGTERM, exit 0", flush=True)


def main() -> int:
    t_start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="dpcc-wheel-") as tmp_name:
        tmp = Path(tmp_name)
        print(f"wheel smoke test in {tmp}", flush=True)
        run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(REPO), "-w", str(tmp / "wheels")], cwd=tmp)
        (wheel,) = (tmp / "wheels").glob("dpcc_arm-*.whl")
        check_wheel(wheel)
        venv = tmp / "venv"
        run([sys.executable, "-m", "venv", str(venv)], cwd=tmp)
        py, dpcc = venv / "bin" / "python", venv / "bin" / "dpcc"
        # --no-compile: byte-compiling every dependency costs ~10 s of CPU; what runs compiles on import.
        run([str(py), "-m", "pip", "install", "-q", "--no-compile", "--disable-pip-version-check", str(wheel)],
            cwd=tmp)

        work = tmp / "work"
        work.mkdir()
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "DPCC_ARM_MODELS")}
        where = run([str(py), "-c", "import app, app.resources as r; print(app.__file__); "
                     "print(r.arm_models_dir()); print(r.static_dir())"], cwd=work, env=env).stdout.split()
        if not all(p.startswith(str(venv)) for p in where):
            sys.exit(f"FAILED: the installed package reads outside the venv: {where}")

        run([str(dpcc), "experiment", "--task", "maze", "--train-circuits", "1", "--dpcc-circuits", "1",
             "--out", "exp"], cwd=work, env=env)
        summary = json.loads((work / "exp" / "summary.json").read_text())
        if not (work / "exp" / "fig4_angles.png").is_file() or not summary.get("phases"):
            sys.exit(f"FAILED: experiment outputs incomplete: {sorted(p.name for p in (work / 'exp').iterdir())}")

        serve_until_healthy(dpcc, work, env)
        sessions = sorted((work / "runs" / "sessions").iterdir())
        if not sessions:
            sys.exit("FAILED: serve recorded no session")
        run([str(dpcc), "replay", str(sessions[-1]), "--out", "replay.png"], cwd=work, env=env)
        run([str(dpcc), "export", str(sessions[-1]), "--format", "csv", "--out", "steps.csv"], cwd=work, env=env)
    print(f"wheel smoke test passed in {time.monotonic() - t_start:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
