"""Rendered data sets: frames drawn only near the target give the whole frames' samples."""

import numpy as np
import pytest

from momentvs.datasets.generate import GenerateConfig, compute_chunk

CASES = [("clean", "binary"), ("realistic", "binary"), ("realistic", "coverage")]


@pytest.mark.parametrize(("profile", "moments"), CASES)
def test_clipped_rendering_gives_the_whole_frames_samples(profile, moments):
    cfg = GenerateConfig(240, 4, "d415-640x480", "pin", profile, "render", 120, moments)
    for k in range(2):
        fast = compute_chunk(cfg, k)
        whole = compute_chunk(cfg, k, reference=True)
        assert np.array_equal(fast["reason"], whole["reason"])
        assert np.array_equal(fast["area_px"], whole["area_px"])
        assert np.array_equal(fast["camera_pose"], whole["camera_pose"])
        ok = fast["valid"]
        assert ok.mean() > 0.9
        for key in ("m", "mu"):  # the tracked block's sums differ from the full frame's in rounding
            assert np.allclose(fast[key][ok], whole[key][ok], rtol=1e-10, atol=1e-18)
            assert np.isnan(fast[key][~ok]).all()
