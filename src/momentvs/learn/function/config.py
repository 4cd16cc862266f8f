"""Options and results of a function-feature optimization (thesis 4.3, Table 4.5); no torch.

:class:`CostWeights` are the hyperparameters of cost functions I (eqs. 4.9-4.14), II
(eqs. 4.15-4.16) and III (ours, 6.2.2), :class:`TrainConfig` those of one optimization and
:class:`TrainResult` its outcome. They live apart from the torch code so that a saved model's
configuration can be read (:func:`momentvs.learn.function.io.train_config_from_meta`) without
torch.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from momentvs.errors import InputError
from momentvs.learn.function.structure import dof_index

if TYPE_CHECKING:  # pragma: no cover
    from momentvs.learn.function.model import FunctionFeature

__all__ = ["CostWeights", "TrainConfig", "TrainResult"]


@dataclass(frozen=True)
class CostWeights:
    """Hyperparameters of the costs (Table 4.5 defaults; ``mono`` etc. for cost III)."""

    lambda1: float = 1e3  # difference penalty weight, eq. 4.14
    lambda2: float = 10.0  # correlation penalty weight, eq. 4.14
    delta_min: float = 1.0  # eq. 4.10
    delta: float = 0.1  # threshold, eq. 4.15
    eta: float = 1e-2  # exponential scale, eq. 4.15
    lambda3: float = 1e3  # penalty weight, eq. 4.15
    lambda_mono: float = 100.0  # cost III: monotonicity hinge weight
    mono_margin: float = 0.5  # cost III: least slope dF/dtheta (1/rad) along the sweeps
    lambda_pole: float = 100.0  # cost III: barrier keeping the denominator B >= b_min
    b_min: float = 0.5
    exp_cap: float = 20.0  # cost II in training: exponent eta (d - delta) exact up to this


@dataclass(frozen=True)
class TrainConfig:
    """Options of one optimization (4.3, Table 4.5 defaults).

    ``axis`` "x" / "y" (R_x, R_y) or any of :data:`~momentvs.learn.function.structure.DOFS`;
    ``cost`` 1, 2 or 3; ``init`` "random" or "literature"; ``init_from`` a saved model folder
    to start from (4.3 step 1, "loaded from a previously saved state", e.g. cost II from the
    cost-I model; its structure is kept); ``batch_size`` samples per Adam step (None: the
    whole set, one step per epoch); the learning rate is multiplied by ``plateau_factor`` when
    the training cost has not fallen by ``plateau_threshold`` (relative) for
    ``plateau_patience`` epochs. ``dtype`` "auto" is float64 where the fused kernels run (fixed
    signed powers, numba present) and float32 otherwise (cost II is overflow-free with its
    capped exponent, :func:`~momentvs.learn.function.costs.penalty_ii`; the cost itself is
    summed in float64).
    """

    axis: str = "x"
    cost: int = 1
    epochs: int = 500
    learning_rate: float = 1e-2
    batch_size: int | None = None
    weights: CostWeights = field(default_factory=CostWeights)
    structure_literature: tuple[str, ...] = ()
    signed_powers: bool = False
    init: str = "random"
    init_from: str | None = None
    seed: int = 0
    plateau_factor: float = 0.5
    plateau_patience: int = 10
    plateau_threshold: float = 1e-3
    min_learning_rate: float = 1e-5
    grad_clip: float = 10.0
    dtype: str = "auto"  # float32, float64; auto: see above
    threads: int = 1

    def check(self) -> None:
        """Raise InputError for an option out of range."""
        dof_index(self.axis)
        if self.cost not in (1, 2, 3):
            raise InputError(f"--cost must be 1, 2 or 3, got {self.cost}")
        if self.epochs < 1:
            raise InputError(f"--epochs must be >= 1, got {self.epochs}")
        if self.init not in ("random", "literature"):
            raise InputError(f"init must be 'random' or 'literature', got {self.init!r}")
        if self.batch_size is not None and self.batch_size < 2:
            raise InputError("batch size must be >= 2")
        if self.dtype not in ("auto", "float32", "float64"):
            raise InputError("dtype must be auto, float32 or float64")


@dataclass
class TrainResult:
    """The best model (by validation cost) and the per-epoch history."""

    model: FunctionFeature
    config: TrainConfig
    history: dict[str, list[float]]
    best_epoch: int
    best_val_cost: float
    seconds: float
