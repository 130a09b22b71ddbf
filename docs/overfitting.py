"""Too many features for the data: the lecture's degree-15 polynomial, fitted by this project's own least squares.

With γ = 0 and one action, `lspi`'s LSTD-Q solve is ridge regression of the rewards on the features, so
fitting polynomial features of growing degree to 16 noisy samples of a smooth curve shows what the lecture
shows: the training error falls to zero while the error on new points explodes.

    .venv/bin/python docs/overfitting.py        # prints the errors, writes docs/overfitting.png
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from learners import LSPI

DEGREES = (1, 2, 3, 5, 9, 15)
SAMPLES = 16


def truth(x: np.ndarray) -> np.ndarray:
    return np.sin(2.5 * x) + 0.5 * x


def polynomial(x: np.ndarray, degree: int) -> np.ndarray:
    """(len(x), 1, degree + 1) features 1, x, …, x^degree: one state per point, one action."""
    return np.vander(x, degree + 1, increasing=True)[:, None, :]


def fit(x: np.ndarray, y: np.ndarray, degree: int) -> np.ndarray:
    """Weights of the degree-`degree` least-squares fit, learnt by LSPI from one sample per point."""
    agent = LSPI(len(x), 1, polynomial(x, degree), seed=0, gamma=0.0, ridge=1e-12, k=0.0, refit_every=len(x))
    mask = np.ones(1, dtype=np.int8)
    for state, reward in enumerate(y):
        agent.act(state, mask)
        agent.update(state, 0, float(reward), state, mask)
    return np.array(agent.weights())


def main() -> None:
    rng = np.random.default_rng(0)
    x_train = np.sort(rng.uniform(-1.0, 1.0, SAMPLES))
    y_train = truth(x_train) + 0.15 * rng.normal(size=SAMPLES)
    x_test = rng.uniform(-1.0, 1.0, 500)
    y_test = truth(x_test) + 0.15 * rng.normal(size=500)
    grid = np.linspace(-1.0, 1.0, 400)
    figure, (curves, errors) = plt.subplots(1, 2, figsize=(11, 4.2))
    curves.scatter(x_train, y_train, color="black", zorder=3, label=f"{SAMPLES} samples")
    rows = []
    for degree in DEGREES:
        weights = fit(x_train, y_train, degree)
        train = float(np.sqrt(np.mean((polynomial(x_train, degree)[:, 0] @ weights - y_train) ** 2)))
        test = float(np.sqrt(np.mean((polynomial(x_test, degree)[:, 0] @ weights - y_test) ** 2)))
        rows.append((degree, train, test))
        if degree in (1, 3, 15):
            curves.plot(grid, polynomial(grid, degree)[:, 0] @ weights, label=f"degree {degree}")
        print(f"degree {degree:2d}: training RMSE {train:.3f}, test RMSE {test:.3f}")
    curves.plot(grid, truth(grid), color="grey", linestyle="--", label="truth")
    curves.set_ylim(-3, 3)
    curves.set_title("least-squares fits (lspi with γ = 0)")
    curves.set_xlabel("input x (one feature before the polynomial)")
    curves.set_ylabel("target y (reward)")
    curves.legend(fontsize=8, loc="lower right")
    degrees, train, test = zip(*rows, strict=True)
    errors.semilogy(degrees, train, "o-", label="training")
    errors.semilogy(degrees, test, "o-", label="test (500 new points)")
    errors.set_xlabel("polynomial degree (features - 1)")
    errors.set_ylabel("RMSE")
    errors.set_title(f"{SAMPLES} samples: more features than data overfit")
    errors.legend()
    figure.tight_layout()
    output = Path(__file__).with_name("overfitting.png")
    figure.savefig(output, dpi=110)
    print(f"wrote {output}")


if __name__ == "__main__":
    main()
