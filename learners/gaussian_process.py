"""A Gaussian process over physical moves, grown one tried move at a time: `move_kernel` (a move's reward is its
size times a smooth function of its midpoint, per direction), `MoveGP` (the inverse Cholesky factor extended in
O(n²), the posterior at every candidate move in O(n·M)) and `fit_hyperparameters` (marginal likelihood).
"""

from __future__ import annotations

import math

import numpy as np

from learners.settings import LearnerConfigError

# A move's inputs: (arm angle, hand angle, arm change, hand change) in degrees, then a label: moves with different
# labels are independent (a task gives every move label 1; `independent_moves` one label per pair). A move changes
# one joint, in one of four directions, or none (an illegal one).
INPUT_COLUMNS = 5
DIRECTIONS = 4
# The hyperparameters, in this order: length scale of the arm and of the hand (degrees of the move's midpoint),
# signal variance (reward per degree, squared), noise variance (reward, squared), and the correlation of a move with
# the reverse move over the same stretch.
HYPERPARAMETERS = ("arm_length_scale", "hand_length_scale", "signal_variance", "noise_variance", "reverse_correlation")
# The grids the marginal likelihood is maximised over, one parameter at a time: length scales as factors of the
# current ones, the noise as a fraction of the signal, the reverse correlation as is.
LENGTH_FACTORS = (0.25, 0.5, 1.0, 2.0, 4.0)
NOISE_RATIOS = (1e-4, 1e-3, 1e-2, 1e-1, 0.3)
REVERSE_CORRELATIONS = (-0.9, -0.5, 0.0)
LENGTH_RANGE = (0.5, 1000.0)  # degrees: the length scales stay within this
FIT_ROUNDS = 2  # sweeps of the one-at-a-time search
FIT_POINTS = 256  # the marginal likelihood reads at most this many tried moves (every k-th), O(FIT_POINTS³) per try
RFF_FEATURES = 256  # random Fourier features of a prior draw (a Thompson sample): its kernel is exact to ~1/16
JITTER = 1e-12  # added to a new pivot's square, relative to the signal variance, so that it stays positive


def independent_moves(n_states: int, n_actions: int) -> np.ndarray:
    """(n_states, n_actions, 5) inputs that make every pair a move of its own (label = pair + 1), which a GP
    learns nothing across: the task-free default, as one-hot features are for the linear agents."""
    inputs = np.zeros((n_states * n_actions, INPUT_COLUMNS))
    inputs[:, 2] = 1.0
    inputs[:, 4] = np.arange(1, n_states * n_actions + 1)
    return inputs.reshape(n_states, n_actions, INPUT_COLUMNS)


# A move's (sizes, midpoints, directions), as `move_parts` gives them.
Parts = tuple[np.ndarray, np.ndarray, np.ndarray]


def move_parts(inputs: np.ndarray) -> Parts:
    """(sizes (n,) in degrees, midpoints (n, 2), directions (n,)) of (n, 5) move inputs. A direction is 0..3 (arm
    up, down, hand up, down) plus 5 times the label, or -1 for no move."""
    arm_change, hand_change = inputs[:, 2], inputs[:, 3]
    sizes = np.abs(arm_change) + np.abs(hand_change)
    directions = np.where(arm_change != 0, (arm_change < 0) * 1, np.where(hand_change != 0, 2 + (hand_change < 0), -1))
    directions = np.where(directions >= 0, directions + DIRECTIONS * np.rint(inputs[:, 4]).astype(np.int64), -1)
    midpoints = inputs[:, :2] + inputs[:, 2:4] / 2
    return sizes, midpoints, directions


def move_kernel(first: np.ndarray, second: np.ndarray, hyperparameters: np.ndarray) -> np.ndarray:
    """(n, m) covariance of the rewards of moves ``first`` (n, 5) and ``second`` (m, 5):
    ``signal_variance · |d||d'| · exp(-|mid - mid'|² / 2ℓ²) · B[dir, dir']``, B = 1 for the same direction, the
    reverse correlation for the other direction of the same joint, else 0. Reward per degree is a smooth function of
    where the move happens; a move of twice the degrees earns twice, so what is learnt carries between grids."""
    return parts_kernel(move_parts(first), move_parts(second), hyperparameters)


def parts_kernel(first: Parts, second: Parts, hyperparameters: np.ndarray) -> np.ndarray:
    """`move_kernel` of moves given by their `move_parts` (a GP keeps its candidates' parts)."""
    arm_scale, hand_scale, signal, _, reverse = hyperparameters
    sizes_a, mids_a, dirs_a = first
    sizes_b, mids_b, dirs_b = second
    squared = ((mids_a[:, None, 0] - mids_b[None, :, 0]) / arm_scale) ** 2
    squared += ((mids_a[:, None, 1] - mids_b[None, :, 1]) / hand_scale) ** 2
    same = (dirs_a[:, None] == dirs_b[None, :]) & (dirs_a[:, None] >= 0)
    joint = ((dirs_a[:, None] // 2) == (dirs_b[None, :] // 2)) & (dirs_a[:, None] >= 0)
    coupling = np.where(same, 1.0, np.where(joint, reverse, 0.0))
    return signal * (sizes_a[:, None] * sizes_b[None, :]) * np.exp(-0.5 * squared) * coupling


def prior_variances(inputs: np.ndarray, hyperparameters: np.ndarray) -> np.ndarray:
    """(n,) the kernel's diagonal for moves ``inputs``: signal variance times the squared size."""
    sizes, _, _ = move_parts(inputs)
    return float(hyperparameters[2]) * sizes**2


def log_marginal_likelihood(inputs: np.ndarray, targets: np.ndarray, hyperparameters: np.ndarray) -> float:
    """log p(targets | inputs, hyperparameters) of the GP with Gaussian noise; -inf if the matrix is not positive."""
    covariance = move_kernel(inputs, inputs, hyperparameters) + hyperparameters[3] * np.eye(len(targets))
    try:
        factor = np.linalg.cholesky(covariance)
    except np.linalg.LinAlgError:
        return -math.inf
    whitened = np.linalg.solve(factor, targets)
    n = len(targets)
    return float(-0.5 * whitened @ whitened - np.log(np.diag(factor)).sum() - 0.5 * n * math.log(2 * math.pi))


def _profiled(inputs: np.ndarray, targets: np.ndarray, hyperparameters: np.ndarray) -> tuple[float, np.ndarray]:
    """The likelihood at the best signal variance for the given shape (length scales, noise ratio, correlation):
    with K = s²(K₁ + ρI), s² = yᵀ(K₁ + ρI)⁻¹y / n in closed form. Returns (log likelihood, the hyperparameters)."""
    ratio = hyperparameters[3] / hyperparameters[2]
    unit = hyperparameters.copy()
    unit[2], unit[3] = 1.0, ratio
    covariance = move_kernel(inputs, inputs, unit) + ratio * np.eye(len(targets))
    try:
        factor = np.linalg.cholesky(covariance)
    except np.linalg.LinAlgError:
        return -math.inf, hyperparameters
    whitened = np.linalg.solve(factor, targets)
    n = len(targets)
    signal = max(float(whitened @ whitened) / n, 1e-300)
    value = -0.5 * n * math.log(signal) - np.log(np.diag(factor)).sum() - 0.5 * n * (1 + math.log(2 * math.pi))
    fitted = unit.copy()
    fitted[2], fitted[3] = signal, signal * ratio
    return float(value), fitted


def fit_hyperparameters(
    inputs: np.ndarray, targets: np.ndarray, start: np.ndarray, signal_bounds: tuple[float, float]
) -> np.ndarray:
    """The hyperparameters of highest marginal likelihood found from ``start`` by a search one at a time over
    LENGTH_FACTORS, NOISE_RATIOS and REVERSE_CORRELATIONS, the signal variance profiled out and kept within
    ``signal_bounds``; at most FIT_POINTS moves (evenly spaced) are read."""
    step = max(1, math.ceil(len(targets) / FIT_POINTS))
    inputs, targets = inputs[::step], targets[::step]
    best_value, best = _profiled(inputs, targets, start)
    for _ in range(FIT_ROUNDS):
        for index in range(len(HYPERPARAMETERS)):
            for candidate in _neighbours(best, index):
                value, fitted = _profiled(inputs, targets, candidate)
                if value > best_value + 1e-9:
                    best_value, best = value, fitted
    best = best.copy()
    low, high = signal_bounds
    ratio = best[3] / best[2]
    best[2] = min(max(best[2], low), high)
    best[3] = best[2] * ratio
    return best


def _neighbours(current: np.ndarray, index: int) -> list[np.ndarray]:
    """``current`` with parameter ``index`` set to each value of its grid (none for the signal variance)."""
    values: list[float]
    if index < 2:
        values = [min(max(current[index] * f, LENGTH_RANGE[0]), LENGTH_RANGE[1]) for f in LENGTH_FACTORS]
    elif index == 3:
        values = [current[2] * ratio for ratio in NOISE_RATIOS]
    elif index == 4:
        values = list(REVERSE_CORRELATIONS)
    else:
        return []
    found = []
    for value in values:
        candidate = current.copy()
        candidate[index] = value
        found.append(candidate)
    return found


def check_hyperparameters(values: np.ndarray) -> None:
    """LearnerConfigError unless ``values`` are 5 finite hyperparameters in range."""
    if values.shape != (len(HYPERPARAMETERS),) or not np.isfinite(values).all():
        raise LearnerConfigError(f"GP hyperparameters must be {len(HYPERPARAMETERS)} finite numbers")
    if (values[:4] <= 0).any() or not -1.0 <= values[4] <= 1.0:
        raise LearnerConfigError("GP length scales and variances must be > 0, the reverse correlation in [-1, 1]")


class MoveGP:
    """The posterior of a Gaussian process (kernel `move_kernel`) at M fixed candidate moves, given n observed.

    Holds the observed inputs (n, 5) and targets (n,), the inverse of the Cholesky factor of K + σ²I (L⁻¹, lower
    triangular, n x n), ``cross`` = L⁻¹ K(observed, candidates) (n x M) and the candidates' posterior variances
    (M,). A new observation extends all three in O(n² + n·M) (the factor's new row from its last column, no
    refactorisation); a changed target costs nothing until the next ``posterior``, O(n² + n·M). Memory
    O(n² + n·M): no M x M matrix.
    """

    def __init__(self, candidates: np.ndarray, hyperparameters: np.ndarray) -> None:
        self.candidates = candidates
        self._candidate_parts = move_parts(candidates)  # computed once: every new move needs its kernel row
        self.hyperparameters = hyperparameters.astype(np.float64, copy=True)
        self.inputs = np.zeros((0, INPUT_COLUMNS))
        self.targets = np.zeros(0)
        self.inverse_factor = np.zeros((0, 0))
        self.cross = np.zeros((0, len(candidates)))
        self._cross_rows = self.cross  # the buffer ``cross`` is the first rows of, with room for more
        self.variances = prior_variances(candidates, self.hyperparameters)

    def add(self, move: np.ndarray, target: float) -> None:
        """Observe ``target`` at ``move`` (5,): one more row of L⁻¹ and of ``cross``, O(n² + n·M)."""
        point = move[None, :]
        covariances = move_kernel(self.inputs, point, self.hyperparameters)[:, 0]
        row = self.inverse_factor @ covariances  # L⁻¹ k: the new row of L left of its diagonal
        signal, noise = self.hyperparameters[2], self.hyperparameters[3]
        pivot_square = float(prior_variances(point, self.hyperparameters)[0] + noise - row @ row)
        pivot = math.sqrt(max(pivot_square, JITTER * signal + noise * 1e-6))
        n = len(self.targets)
        inverse = np.zeros((n + 1, n + 1))
        inverse[:n, :n] = self.inverse_factor
        inverse[n, :n] = -(row @ self.inverse_factor) / pivot
        inverse[n, n] = 1.0 / pivot
        point_kernel = parts_kernel(move_parts(point), self._candidate_parts, self.hyperparameters)[0]
        cross_row = (point_kernel - row @ self.cross) / pivot
        self.inverse_factor = inverse
        if self.cross.base is not self._cross_rows or self._cross_rows.shape[0] <= n:
            grown = np.empty((max(16, 2 * (n + 1)), len(self.candidates)))  # rows doubled: O(M) per move amortised
            grown[:n] = self.cross
            self._cross_rows = grown
        self._cross_rows[n] = cross_row
        self.cross = self._cross_rows[: n + 1]
        self.variances = np.maximum(self.variances - cross_row**2, 0.0)
        self.inputs = np.vstack([self.inputs, point])
        self.targets = np.append(self.targets, target)

    def posterior(self) -> tuple[np.ndarray, np.ndarray]:
        """(means, standard deviations) of the candidates' rewards, each (M,)."""
        weights = self.inverse_factor @ self.targets
        return self.cross.T @ weights, np.sqrt(self.variances)

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """(M,) one joint draw of the posterior at the candidates, by pathwise conditioning (Wilson et al. 2020): a
        prior draw f at candidates and observed moves, moved by K(·, X)(K + σ²I)⁻¹ (y − f(X) − ε), ε ~ N(0, σ²)."""
        n = len(self.targets)
        draw = prior_sample(np.vstack([self.candidates, self.inputs]), self.hyperparameters, rng)
        noise = rng.standard_normal(n) * math.sqrt(self.hyperparameters[3])
        residuals = self.targets - draw[len(self.candidates) :] - noise
        return draw[: len(self.candidates)] + self.cross.T @ (self.inverse_factor @ residuals)

    def refactor(self, hyperparameters: np.ndarray) -> None:
        """Adopt ``hyperparameters`` and rebuild L⁻¹, ``cross`` and the variances from the observations, O(n³ + n²M)."""
        self.hyperparameters = hyperparameters.astype(np.float64, copy=True)
        n = len(self.targets)
        covariance = move_kernel(self.inputs, self.inputs, self.hyperparameters) + self.hyperparameters[3] * np.eye(n)
        factor = np.linalg.cholesky(covariance)
        self.inverse_factor = np.tril(np.linalg.solve(factor, np.eye(n)))
        self.cross = self.inverse_factor @ parts_kernel(
            move_parts(self.inputs), self._candidate_parts, self.hyperparameters
        )
        self.variances = np.maximum(prior_variances(self.candidates, self.hyperparameters) - (self.cross**2).sum(0), 0)


def prior_sample(inputs: np.ndarray, hyperparameters: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(n,) one joint draw of the prior at moves ``inputs`` (n, 5), by random Fourier features (Rahimi and Recht
    2007): each joint's reward per degree is RFF_FEATURES cosines of the midpoint, with independent weights per
    label, the reverse direction's weights correlated by the reverse correlation; times the move's size."""
    arm_scale, hand_scale, signal, _, reverse = hyperparameters
    sizes, midpoints, directions = move_parts(inputs)
    frequencies = rng.standard_normal((2, RFF_FEATURES)) / np.array([[arm_scale], [hand_scale]])
    phases = rng.uniform(0.0, 2 * math.pi, RFF_FEATURES)
    groups, group_of = np.unique(np.where(directions >= 0, directions // 2, -1), return_inverse=True)
    first, second = rng.standard_normal((2, groups.size, RFF_FEATURES))
    # Direction d of a joint: even d (up) takes the first weights, odd d (down) ρ·first + sqrt(1 - ρ²)·second.
    down = (directions % 2 == 1)[:, None]
    weights = np.where(down, reverse * first[group_of] + math.sqrt(1 - reverse**2) * second[group_of], first[group_of])
    cosines = np.cos(midpoints @ frequencies + phases) * math.sqrt(2.0 / RFF_FEATURES)
    return np.where(directions >= 0, math.sqrt(signal) * sizes * (cosines * weights).sum(axis=1), 0.0)


def pack_lower(matrix: np.ndarray) -> np.ndarray:
    """The lower triangle of a square matrix, row by row, as a flat array of n(n+1)/2."""
    return matrix[np.tril_indices(matrix.shape[0])].copy()


def unpack_lower(packed: np.ndarray, n: int, name: str) -> np.ndarray:
    """The (n, n) lower-triangular matrix ``pack_lower`` flattened, checked as a Cholesky factor's inverse (finite,
    positive diagonal), or LearnerConfigError."""
    if packed.shape != (n * (n + 1) // 2,):
        raise LearnerConfigError(f"checkpoint array {name!r} has {packed.size} entries, expected {n * (n + 1) // 2}")
    matrix = np.zeros((n, n))
    matrix[np.tril_indices(n)] = packed
    if not np.isfinite(matrix).all() or (np.diag(matrix) <= 0).any():
        raise LearnerConfigError(f"checkpoint array {name!r} is no Cholesky factor: NaN or a non-positive diagonal")
    return matrix
