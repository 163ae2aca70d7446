"""Multi-output ARX models (thesis eq. 36): identification, free-run simulation, stability,
and choice of the orders by cross-validation.

Eq. 36 with vector signals, y(t) of n_y outputs and u(t) of n_u inputs, plus an intercept
(the inputs and the head pose have non-zero means):

    y(t) + A_1 y(t-1) + ... + A_na y(t-na) = B_1 u(t-nk) + ... + B_nb u(t-nk-nb+1) + c + e(t)

``A_k`` are full n_y x n_y matrices (the head axes may drive each other) and ``B_j`` are
n_y x n_u. Identification is ordinary least squares on the equation error; columns are
scaled before solving, which changes the conditioning and not the solution.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from worker.errors import VisproError


@dataclass
class ArxModel:
    """An identified ARX model.

    Attributes
    ----------
    A : ndarray [shape=(na, n_y, n_y)]
        ``A[k-1]`` multiplies y(t-k) on the left-hand side of eq. 36.
    B : ndarray [shape=(nb, n_y, n_u)]
        ``B[j-1]`` multiplies u(t-nk-j+1).
    c : ndarray [shape=(n_y,)]
    nk : int
        Input delay in frames (0 allows a direct term).
    """

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    nk: int
    info: dict = field(default_factory=dict)

    @property
    def na(self) -> int:
        return int(self.A.shape[0])

    @property
    def nb(self) -> int:
        return int(self.B.shape[0])

    @property
    def orders(self) -> tuple[int, int, int]:
        return (self.na, self.nb, self.nk)

    @property
    def n_params(self) -> int:
        return int(self.A.size + self.B.size + self.c.size)

    def companion(self) -> np.ndarray:
        """State matrix of the autoregressive part; ndarray [shape=(na*n_y, na*n_y)]."""
        ny, na = self.A.shape[1], self.na
        comp = np.zeros((na * ny, na * ny))
        comp[:ny, :] = -np.concatenate(list(self.A), axis=1)
        comp[ny:, :-ny] = np.eye((na - 1) * ny)
        return comp

    def spectral_radius(self) -> float:
        """Largest eigenvalue modulus of :meth:`companion`; the simulation diverges if >= 1."""
        if self.na == 0:
            return 0.0
        return float(np.max(np.abs(np.linalg.eigvals(self.companion()))))

    @property
    def stable(self) -> bool:
        return self.spectral_radius() < 1.0


def max_lag(na: int, nb: int, nk: int) -> int:
    """Frames of history one equation needs: max(na, nk + nb - 1)."""
    return max(na, nk + nb - 1, 0)


def regression_rows(mask: np.ndarray, *, lag: int) -> np.ndarray:
    """Frames t whose equation uses only frames t-lag..t, all inside ``mask``.

    Returns
    -------
    ndarray [shape=(n_rows,), dtype=int]
    """
    mask = np.asarray(mask, dtype=bool)
    bad = np.concatenate([[0], np.cumsum(~mask)])
    t = np.arange(lag, mask.size)
    return t[(bad[t + 1] - bad[t - lag]) == 0]


def _regressors(
    y: np.ndarray, u: np.ndarray, rows: np.ndarray, na: int, nb: int, nk: int
) -> np.ndarray:
    cols = [y[rows - k] for k in range(1, na + 1)]
    cols += [u[rows - nk - j] for j in range(nb)]
    cols.append(np.ones((rows.size, 1)))
    return np.concatenate(cols, axis=1)


def fit_arx(
    y: np.ndarray,
    u: np.ndarray,
    *,
    na: int = 4,
    nb: int = 4,
    nk: int = 1,
    train_mask: np.ndarray | None = None,
    ridge: float = 0.0,
) -> ArxModel:
    """Least-squares identification of eq. 36.

    Parameters
    ----------
    y : ndarray [shape=(n_frames, n_y)]
        Outputs (head pitch, yaw, roll).
    u : ndarray [shape=(n_frames, n_u)]
        Exogenous inputs on the same frames.
    na, nb, nk : int
        Eq. 36's orders (the thesis used 4, 4, 1).
    train_mask : ndarray [shape=(n_frames,), dtype=bool] or None
        Frames that may be used; an equation is used only if all the frames it touches are in
        the mask, so a hole (the held-out segment) never leaks into the fit.
    ridge : float
        Optional ridge penalty on the scaled columns (0: plain least squares).

    Raises
    ------
    VisproError
        Fewer usable equations than twice the number of parameters per output.
    """
    y = np.asarray(y, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    if y.ndim != 2 or u.ndim != 2 or y.shape[0] != u.shape[0]:
        raise ValueError(f"y {y.shape} and u {u.shape} must be 2-D with the same frames")
    if na < 0 or nb < 1 or nk < 0:
        raise VisproError(f"ARX orders need na >= 0, nb >= 1, nk >= 0 (got {na}, {nb}, {nk})")
    mask = np.ones(y.shape[0], dtype=bool) if train_mask is None else np.asarray(train_mask)
    rows = regression_rows(mask, lag=max_lag(na, nb, nk))
    ny, nu = y.shape[1], u.shape[1]
    n_par = na * ny + nb * nu + 1
    if rows.size < 2 * n_par:
        raise VisproError(
            f"too little training material for an ARX model of orders "
            f"na={na}, nb={nb}, nk={nk}: {rows.size} usable frames, "
            f"need at least {2 * n_par}"
        )
    phi = _regressors(y, u, rows, na, nb, nk)
    target = y[rows]
    scale = np.sqrt(np.mean(phi**2, axis=0))
    scale[scale == 0] = 1.0
    phis = phi / scale
    # normal equations of the scaled columns: a p x p solve (p <= ~100) instead of an SVD of
    # the whole n x p matrix, 50x faster with these sizes and accurate to ~1e-8 relative
    gram = phis.T @ phis
    if ridge > 0:
        gram += ridge * np.eye(n_par)
    theta_s = np.linalg.lstsq(gram, phis.T @ target, rcond=None)[0]
    theta = theta_s / scale[:, None]  # (n_par, ny)
    A = (
        np.stack([-theta[k * ny : (k + 1) * ny].T for k in range(na)])
        if na
        else np.zeros((0, ny, ny))
    )
    off = na * ny
    B = np.stack([theta[off + j * nu : off + (j + 1) * nu].T for j in range(nb)])
    c = theta[-1].copy()
    resid = target - phi @ theta
    return ArxModel(
        A,
        B,
        c,
        nk,
        info={"n_train_rows": int(rows.size), "residual_std": resid.std(axis=0).tolist()},
    )


def simulate_arx(model: ArxModel, u: np.ndarray, *, y_init: np.ndarray) -> np.ndarray:
    """Free-run simulation: each output is computed from the model's own past outputs.

    Parameters
    ----------
    model : ArxModel
    u : ndarray [shape=(n_frames, n_u)] or [shape=(batch, n_frames, n_u)]
        Inputs; inputs before frame 0 are taken equal to frame 0.
    y_init : ndarray [shape=(n_y,)] or [shape=(batch, n_y)]
        The outputs assumed before frame 0 (never measured head motion: e.g. the training
        mean).

    Returns
    -------
    y : ndarray [shape=(n_frames, n_y)] or [shape=(batch, n_frames, n_y)]
    """
    u = np.asarray(u, dtype=np.float64)
    single = u.ndim == 2
    if single:
        u = u[None]
        y_init = np.asarray(y_init, dtype=np.float64)[None]
    batch, n, nu = u.shape
    ny = model.c.size
    pad = model.nk + model.nb - 1
    upad = np.concatenate([np.repeat(u[:, :1], pad, axis=1), u], axis=1)
    # exogenous part of every frame at once: sum_j B_j u(t-nk-j+1) + c
    drive = np.broadcast_to(model.c, (batch, n, ny)).copy()
    for j in range(model.nb):
        start = pad - model.nk - j
        drive += upad[:, start : start + n] @ model.B[j].T
    na = model.na
    if na == 0:
        y = drive
    else:
        # history, oldest first: frames -na..n-1 flattened so that the state of frame t is the
        # contiguous view hist[:, t*ny:(t+na)*ny] (y(t-na) ... y(t-1))
        a_rev = -np.concatenate(list(model.A[::-1]), axis=1)  # (ny, na*ny), oldest first
        hist = np.empty((batch, (na + n) * ny))
        hist[:, : na * ny] = np.tile(
            np.asarray(y_init, dtype=np.float64).reshape(batch, ny), (1, na)
        )
        a_t = a_rev.T.copy()
        for t in range(n):
            hist[:, (t + na) * ny : (t + na + 1) * ny] = (
                hist[:, t * ny : (t + na) * ny] @ a_t + drive[:, t]
            )
        y = hist[:, na * ny :].reshape(batch, n, ny)
    return y[0] if single else y


@dataclass
class OrderSelection:
    """Result of :func:`select_orders`.

    Attributes
    ----------
    orders : tuple (na, nb, nk)
    validation_nrmse : float
        Mean over outputs of the free-run simulation error on held-out folds, RMS error over
        the RMS deviation of the truth about its mean (1.0 = no better than the fold mean).
    table : list of dict
        Every candidate: orders, n_params, validation_nrmse (None if unstable in a fold).
    n_unstable : int
        Candidates rejected because some fold's fit had spectral radius >= 1.
    """

    orders: tuple[int, int, int]
    validation_nrmse: float
    table: list[dict]
    n_unstable: int
    n_folds: int


DEFAULT_ORDER_GRID = {"na": (1, 2, 3, 4, 6), "nb": (1, 2, 3, 4, 6), "nk": (0, 1, 2)}


def _fold_windows(frames: np.ndarray, *, window: int) -> list[tuple[int, int]]:
    """Contiguous runs of ``frames`` split into windows of at most ``window`` frames."""
    if frames.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(frames) > 1)
    starts = np.concatenate([[frames[0]], frames[breaks + 1]])
    stops = np.concatenate([frames[breaks] + 1, [frames[-1] + 1]])
    out = []
    for a, b in zip(starts, stops, strict=True):
        for s in range(int(a), int(b), window):
            if min(b, s + window) - s >= 2:
                out.append((s, int(min(b, s + window))))
    return out


def validation_error(
    model: ArxModel,
    y: np.ndarray,
    u: np.ndarray,
    windows: list[tuple[int, int]],
    *,
    warmup_frames: int,
    y_init: np.ndarray,
) -> float:
    """Free-run NRMSE of ``model`` over ``windows`` (each simulated from audio alone).

    Each window (start, stop) is simulated from ``start - warmup_frames`` starting at
    ``y_init``; the error counts only frames inside the window.
    """
    if not windows:
        return float("nan")
    length = max(b - a for a, b in windows) + warmup_frames
    batch = np.empty((len(windows), length, u.shape[1]))
    for i, (a, b) in enumerate(windows):
        lo = max(0, a - warmup_frames)
        seg = u[lo:b]
        # left-align: [warm-up..window], then repeat the last input to fill the batch row
        batch[i, : seg.shape[0]] = seg
        batch[i, seg.shape[0] :] = seg[-1]
    sims = simulate_arx(model, batch, y_init=np.tile(y_init, (len(windows), 1)))
    err = np.zeros(y.shape[1])
    dev = np.zeros(y.shape[1])
    truth_all = np.concatenate([y[a:b] for a, b in windows])
    mean = truth_all.mean(axis=0)
    for i, (a, b) in enumerate(windows):
        lo = max(0, a - warmup_frames)
        pred = sims[i, a - lo : b - lo]
        err += ((pred - y[a:b]) ** 2).sum(axis=0)
        dev += ((y[a:b] - mean) ** 2).sum(axis=0)
    dev[dev == 0] = np.inf
    return float(np.mean(np.sqrt(err / dev)))


def select_orders(
    y: np.ndarray,
    u: np.ndarray,
    *,
    train_mask: np.ndarray,
    grid: dict | None = None,
    n_folds: int = 5,
    guard_frames: int = 30,
    window_frames: int = 1200,
    warmup_frames: int = 60,
    rel_tol: float = 0.01,
) -> OrderSelection:
    """Choose (na, nb, nk) by blocked cross-validation of the free-run simulation.

    The training material is cut into ``n_folds`` contiguous blocks; each block in turn is
    held out (with ``guard_frames`` on either side also left out of the fit), the model is fit
    on the rest and simulated from audio alone over the block in windows of
    ``window_frames`` (the length of a stimulus), each after ``warmup_frames`` of warm-up.
    Candidates with an unstable fit in any fold are rejected. Among the rest, the one with
    the fewest parameters whose mean error is within ``rel_tol`` of the best wins (the
    extra coefficients of a larger model fit noise).

    Raises
    ------
    VisproError
        No candidate could be fit stably.
    """
    grid = grid or DEFAULT_ORDER_GRID
    mask = np.asarray(train_mask, dtype=bool)
    frames = np.flatnonzero(mask)
    if n_folds < 2:
        raise VisproError(f"cross-validation needs at least 2 folds, got {n_folds}")
    blocks = np.array_split(frames, n_folds)
    folds = []
    for block in blocks:
        held = np.zeros(mask.size, dtype=bool)
        held[max(0, block[0] - guard_frames) : block[-1] + 1 + guard_frames] = True
        folds.append((mask & ~held, _fold_windows(block, window=window_frames)))
    table: list[dict] = []
    n_unstable = 0
    for na, nb, nk in itertools.product(grid["na"], grid["nb"], grid["nk"]):
        errs, weights, stable = [], [], True
        for fit_mask, windows in folds:
            try:
                model = fit_arx(y, u, na=na, nb=nb, nk=nk, train_mask=fit_mask)
            except VisproError:
                stable = False
                break
            if not model.stable:
                stable = False
                break
            y_init = y[fit_mask].mean(axis=0)
            errs.append(
                validation_error(model, y, u, windows, warmup_frames=warmup_frames, y_init=y_init)
            )
            weights.append(sum(b - a for a, b in windows))
        n_par = na * y.shape[1] + nb * u.shape[1] + 1
        if not stable:
            n_unstable += 1
            table.append(
                {"orders": [na, nb, nk], "n_params": n_par * y.shape[1], "validation_nrmse": None}
            )
            continue
        err = float(np.average(errs, weights=weights))
        table.append(
            {"orders": [na, nb, nk], "n_params": n_par * y.shape[1], "validation_nrmse": err}
        )
    scored = [
        row
        for row in table
        if row["validation_nrmse"] is not None and np.isfinite(row["validation_nrmse"])
    ]
    if not scored:
        raise VisproError(
            "no ARX order in the grid gave a stable model on every fold; the "
            "training material may be too short or the head motion too erratic"
        )
    best = min(row["validation_nrmse"] for row in scored)
    near = [row for row in scored if row["validation_nrmse"] <= best * (1.0 + rel_tol)]
    chosen = min(near, key=lambda row: (row["n_params"], row["validation_nrmse"]))
    return OrderSelection(
        tuple(chosen["orders"]), float(chosen["validation_nrmse"]), table, n_unstable, n_folds
    )
