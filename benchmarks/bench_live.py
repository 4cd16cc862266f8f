"""Live loop latency, frame to datagram, at 640x480 (target: median at most 3 ms; thesis 3.3).

``servo live --camera sim --robot udp://127.0.0.1:P`` (in this process) against
``momentvs robot-server`` (another process, as the lab PC would be), both on a clock sped up
``speed`` times. The figure is the wall time from the frame's arrival (the camera call
returned) to the command's ``sendto`` returning: image pipeline, features, control law,
eq. 3.2, packing, sending. The capture (here the renderer; a real camera delivers frames by
itself) is reported apart.
"""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import replace

from momentvs.cli.servo import LiveOptions, run_live

TARGET_MS = 3.0


def _server(speed: float):
    proc = subprocess.Popen(
        [sys.executable, "-c", "from momentvs.cli import app; app()", "robot-server", "--listen",
         "127.0.0.1:0", "--speed", str(speed), "--pose", "A", "--duration", "120"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    m = re.search(r"udp://127\.0\.0\.1:(\d+)", proc.stderr.readline())
    if m is None:
        proc.kill()
        raise RuntimeError("robot-server did not start")
    return proc, int(m.group(1))


def main(duration_s: float = 10.0, speed: float = 2.0, methods=("liu", "tahri", "pbvs")) -> dict:
    """Print and return the per-stage median latencies [ms] of one live run per method."""
    out = {}
    base = LiveOptions(camera="sim", intrinsics="d415-640x480", duration_s=duration_s,
                       speed=speed, status=False, state_timeout_s=2.0)  # fmt: skip
    for method in methods:
        proc, port = _server(speed)
        try:
            res = run_live(replace(base, method=method, robot=f"udp://127.0.0.1:{port}"))
        finally:
            proc.kill()
            proc.communicate()
        lat = res["summary"]["live"]["latency_ms"]
        f2d = lat["frame_to_datagram"]
        out[method] = {k: v["median"] for k, v in lat.items() if v}
        stages = ", ".join(f"{k} {v['median']:.2f}" for k, v in lat.items() if v)
        verdict = "ok" if f2d["median"] <= TARGET_MS else "OVER TARGET"
        print(f"{method:6s}: frame->datagram median {f2d['median']:.2f} ms, p95 {f2d['p95']:.2f}, "
              f"max {f2d['max']:.2f} ({f2d['n']} ticks; target <= {TARGET_MS:g} ms: {verdict}); "
              f"stages (median ms): {stages}")  # fmt: skip
    return out


if __name__ == "__main__":
    main()
