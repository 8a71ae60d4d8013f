"""A small linear SVM: L2-regularised squared-hinge loss (liblinear's L2R_L2LOSS_SVC objective),
solved in the primal with L-BFGS. Deterministic (no sampling), for BING's two training stages."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def fit_linear_svm(
    x: ArrayLike, y: ArrayLike, *, c: float = 1.0, max_iter: int = 2000,
) -> tuple[NDArray[np.float64], float]:
    """Weights ``w`` (D,) and bias ``b`` minimising
    ``0.5 |w|^2 + c * sum_i max(0, 1 - y_i (x_i . w + b))^2`` (the bias is not regularised).

    Args:
        x: (N, D) features.
        y: (N,) labels in {-1, +1}; one class alone gives ``w = 0``, ``b = y`` (one of the
            minimisers: the loss is 0 for any ``|b| >= 1`` then).
        c: loss weight (> 0).
        max_iter: L-BFGS iteration limit.
    """
    from scipy.optimize import minimize

    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64).reshape(-1)
    if xs.ndim != 2 or xs.shape[0] != ys.shape[0] or xs.shape[0] == 0:
        raise ValueError(
            f"x, y: expected (N, D) features and (N,) labels with N > 0, got {xs.shape} and "
            f"{ys.shape}"
        )
    if not np.isin(ys, (-1.0, 1.0)).all():
        raise ValueError(f"y: expected labels in {{-1, +1}}, got {np.unique(ys).tolist()}")
    if not c > 0:
        raise ValueError(f"c: expected a positive number, got {c}")
    d = xs.shape[1]
    if (ys == ys[0]).all():
        return np.zeros(d), float(ys[0])

    def objective(theta: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        w, b = theta[:d], theta[d]
        slack = np.maximum(0.0, 1.0 - ys * (xs @ w + b))
        loss = 0.5 * float(w @ w) + c * float(slack @ slack)
        coef = -2.0 * c * slack * ys
        grad = np.empty(d + 1)
        grad[:d] = w + xs.T @ coef
        grad[d] = coef.sum()
        return loss, grad

    result = minimize(objective, np.zeros(d + 1), jac=True, method="L-BFGS-B",
                      options={"maxiter": max_iter, "gtol": 1e-9, "ftol": 1e-15})
    theta = np.asarray(result.x, dtype=np.float64)
    return theta[:d].copy(), float(theta[d])
