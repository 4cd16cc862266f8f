r"""Domain randomization of the lighting, exposure, colour and noise of rendered frames
(issue 16: learned features that hold on lightings they never saw).

A profile's lighting is a state of its renderer (:class:`~momentvs.sim.profiles.Shading`: the
gradient's direction, the noise tiles, the sun of a ``space`` scene), drawn once from its seed,
so a data set of one seed holds one lighting, and a model trained on it learns that lighting's
bias of the moments (the exposure, noise and blur it has; the gradient's shift of the coverage
image's edge is gone since the pipeline reads the colours as affine models,
docs/coverage_colour.md). :func:`random_lighting` draws a new lighting from
:class:`LightingRanges`: a profile of the same family with its amounts drawn (gradient and its
direction, vignetting, per-frame colour jitter, sensor noise, blur), an exposure (a gain on
every colour of the scene) and a white balance (a gain per channel). :func:`lit_scene` applies
the gains to the target's colours and to the table's. The image pipeline keeps the nominal
target, as a real camera's would: frames the lighting pushes out of the marker's RGB range are
invalid.

Data sets draw one lighting per chunk (``dataset generate --lighting random``,
:mod:`momentvs.datasets.generate`); the ``space`` profile keeps its model and draws a new sun
every frame (``Sunlight(per_frame=True)``) besides the amounts above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from momentvs.errors import InputError
from momentvs.sim.profiles import Profile, resolve_profile

__all__ = ["DEFAULT_RANGES", "Lighting", "LightingRanges", "lit_scene", "random_lighting"]


@dataclass(frozen=True)
class LightingRanges:
    """Uniform ranges of what :func:`random_lighting` draws (``(lo, hi)``; equal ends fix it).

    The defaults span the ``realistic`` profile's amounts (gradient 0.08, vignetting 0.06,
    colour jitter 3, noise 2.5 levels, blur 0.6 px) with room on both sides.

    Attributes
    ----------
    gradient, vignette : (lo, hi)
        Peak relative change of the lighting gradient (its direction uniform) and the relative
        darkening at the frame corners.
    colour_jitter, noise_sigma : (lo, hi)
        Per-frame colour offset and sensor noise (levels, standard deviations).
    blur_sigma : (lo, hi)
        Gaussian blur (pixels).
    exposure : (lo, hi)
        Gain on every colour of the scene (marker, plate, table).
    white_balance : float
        Standard deviation of an extra gain per colour channel (clipped to +-2.5 of them).
    """

    gradient: tuple[float, float] = (0.0, 0.16)
    vignette: tuple[float, float] = (0.0, 0.12)
    colour_jitter: tuple[float, float] = (0.0, 5.0)
    noise_sigma: tuple[float, float] = (1.0, 4.5)
    blur_sigma: tuple[float, float] = (0.35, 0.9)
    exposure: tuple[float, float] = (0.85, 1.1)
    white_balance: float = 0.03

    def __post_init__(self):
        for name in ("gradient", "vignette", "colour_jitter", "noise_sigma", "blur_sigma",
                     "exposure"):  # fmt: skip
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
                raise InputError(f"LightingRanges.{name} must be a range 0 <= lo <= hi, "
                                 f"got {(lo, hi)}")  # fmt: skip
        if not self.exposure[0] > 0:
            raise InputError("LightingRanges.exposure must be > 0")
        if not (math.isfinite(self.white_balance) and 0.0 <= self.white_balance < 0.3):
            raise InputError("LightingRanges.white_balance must lie in [0, 0.3)")


DEFAULT_RANGES = LightingRanges()


@dataclass(frozen=True)
class Lighting:
    """One drawn lighting: the render profile and the colour gain (3,) of the scene."""

    profile: Profile
    gain: tuple[float, float, float]

    def as_dict(self) -> dict:
        p = self.profile
        return {"profile": p.name, "gradient": p.gradient, "vignette": p.vignette,
                "colour_jitter": p.colour_jitter, "noise_sigma": p.noise_sigma,
                "blur_sigma": p.blur_sigma, "gain": list(self.gain)}  # fmt: skip


def _uniform(rng: np.random.Generator, lo_hi) -> float:
    lo, hi = lo_hi
    return float(lo + (hi - lo) * rng.random())


def random_lighting(base, rng: np.random.Generator,
                    ranges: LightingRanges = DEFAULT_RANGES) -> Lighting:  # fmt: skip
    """A lighting of the family of profile ``base`` (a :class:`Profile` or its name) with its
    amounts drawn from ``ranges``; always draws ten numbers from ``rng``, in a fixed order.

    The clean profile has nothing to vary (returned as is, gain 1). The pose jitter and the
    background stay the base's; a sunlit profile (``space``) gets a new sun every frame.
    """
    base = resolve_profile(base)
    u = [ranges.gradient, ranges.vignette, ranges.colour_jitter, ranges.noise_sigma,
         ranges.blur_sigma, ranges.exposure]  # fmt: skip
    values = [_uniform(rng, r) for r in u]
    wb = np.clip(rng.standard_normal(3), -2.5, 2.5) * ranges.white_balance
    rng.random()  # a spare draw: room for one more amount without moving the others
    if base.name == "clean" or base == Profile("clean"):
        return Lighting(base, (1.0, 1.0, 1.0))
    gradient, vignette, jitter, noise, blur, exposure = values
    changes = dict(vignette=vignette, colour_jitter=jitter, noise_sigma=noise, blur_sigma=blur)
    if base.sunlight is None:
        changes["gradient"] = gradient
    else:
        changes["sunlight"] = replace(base.sunlight, per_frame=True)
    gain = tuple(float(exposure * (1.0 + w)) for w in wb)
    return Lighting(replace(base, **changes), gain)


def _scaled(colour, gain) -> tuple[int, int, int]:
    return tuple(int(min(255, max(0, round(c * g)))) for c, g in zip(colour, gain, strict=True))


def lit_scene(target, table_colour, gain):
    """The target (its marker and plate colours) and the table colour under the colour
    ``gain`` (3,) of a :class:`Lighting`, clipped to 0..255; the segmentation range is the
    nominal one (what the image pipeline is configured with)."""
    lit = replace(target, colour=_scaled(target.colour, gain),
                  plate_colour=_scaled(target.plate_colour, gain))  # fmt: skip
    return lit, _scaled(table_colour, gain)
