"""The README's Python API example runs as printed."""

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_python_api_example_runs():
    text = README.read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "no python block in README.md"
    mask = np.zeros((480, 640), bool)
    mask[200:260, 300:380] = True
    scope = {"mask": mask}
    exec(compile(blocks[0], "README.md", "exec"), scope)  # noqa: S102 - our own README
    assert scope["result"].valid and scope["truth"].moments.m00 > 0
    log = scope["log"]
    assert log.stop_reason.value in ("duration", "converged")
    assert np.all(np.abs(log.pose_error_mm_deg[-1, :3]) < 10.0)  # tahri from B, 20 s
