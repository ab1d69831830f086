"""Independent references for the tests: plain NumPy, written from the paper, not from azacc."""

import numpy as np

import azacc


def random_scene(rng, m: int, spread_km: float = 300.0) -> azacc.Scene:
    """M radars with realistic accuracies (docs/model.md, section 9) scattered over a square."""
    return azacc.Scene(
        positions=rng.uniform(-spread_km, spread_km, (m, 2)),
        sigma_range=rng.uniform(0.03, 0.15, m),  # km
        sigma_azimuth=np.radians(rng.uniform(0.03, 0.2, m)),
        n=rng.integers(10, 61, m).astype(float),
    )


def random_points(rng, scene: azacc.Scene, count: int, min_distance_km: float = 5.0) -> np.ndarray:
    """Points over the scene's extent, at least `min_distance_km` from every radar."""
    pos = np.asarray(scene.positions)
    lo, hi = pos.min(0) - 100, pos.max(0) + 100
    points = []
    while len(points) < count:
        p = rng.uniform(lo, hi)
        if np.min(np.hypot(*(pos - p).T)) > min_distance_km:
            points.append(p)
    return np.array(points)


def balanced_schedule(rng, n, centre_s: float = 500.0):
    """Each radar k measures n_k times, periodically with its own period and phase, all centred on
    the same instant: the balance condition (7) holds exactly."""
    times, radar = [], []
    for k, count in enumerate(np.asarray(n).astype(int)):
        period = rng.uniform(4.0, 12.0)
        times.append(centre_s + period * (np.arange(count) - (count - 1) / 2))
        radar.append(np.full(count, k))
    return np.concatenate(times), np.concatenate(radar)


def gls_matrices(scene: azacc.Scene, point, times, radar):
    """C_i, and (D_k D_kᵀ)⁻¹ for every measurement i, as eq. (4) writes them, frozen at x* (eq. 2)."""
    pos = np.asarray(scene.positions)
    m = pos.shape[0]
    cs, ws = [], []
    for t, k in zip(times, radar):
        d = np.asarray(point) - pos[k]
        r = np.hypot(*d)
        e1 = d / r
        e2 = np.array([e1[1], -e1[0]])  # e_1 turned clockwise
        c = np.zeros((2, 4 + m))
        c[:, :2] = np.eye(2)
        c[:, 2:4] = t * np.eye(2)
        c[:, 4 + k] = r * e2
        dk = np.column_stack([e1 * float(scene.sigma_range[k]), e2 * r * float(scene.sigma_azimuth[k])])
        cs.append(c)
        ws.append(np.linalg.inv(dk @ dk.T))
    return np.array(cs), np.array(ws)


def eq5_bias_covariance(scene: azacc.Scene, point, times, radar) -> np.ndarray:
    """P_λλ by eq. (5) summed measurement by measurement: P = (Σ C_iᵀ (D D ᵀ)⁻¹ C_i)⁻¹."""
    cs, ws = gls_matrices(scene, point, times, radar)
    info = np.einsum("nai,nab,nbj->ij", cs, ws, cs)
    return np.linalg.inv(info)[4:, 4:]


def central_difference(f, x: np.ndarray, rel_step: float = 1e-6, with_noise: bool = False):
    """Central finite-difference gradient of the scalar f at x (any shape).

    With `with_noise`, also the rounding noise of each component, 4 ε |f(x)| / h: the two
    evaluations carry an error of about ε |f| each, divided by 2h. (The truncation error,
    h² f‴ / 6, is far below it for the smooth functions tested here.)
    """
    x = np.asarray(x, dtype=np.float64)
    grad = np.zeros_like(x)
    noise = np.zeros_like(x)
    fx = abs(float(f(x)))
    for idx in np.ndindex(x.shape):
        h = rel_step * max(abs(x[idx]), 1.0)
        up, down = x.copy(), x.copy()
        up[idx] += h
        down[idx] -= h
        grad[idx] = (float(f(up)) - float(f(down))) / (2 * h)
        noise[idx] = 4 * np.finfo(np.float64).eps * fx / h
    return (grad, noise) if with_noise else grad


def assert_gradient_matches(grad, f, x, rtol: float = 1e-6):
    """`grad` equals the central difference of f at x within rtol plus the difference's own noise."""
    fd, noise = central_difference(f, x, with_noise=True)
    err = np.abs(np.asarray(grad) - fd)
    bound = rtol * np.abs(fd) + noise
    assert np.all(err <= bound), f"gradient mismatch: worst error / bound = {np.max(err / bound):.3g}"


def visibilities(scene, points, cover):
    """v (points, radars) written out: 1 without coverage, a step (sharp) or two logistic steps
    of the transition width at min_range and min(max_range, horizon)."""
    d = points[:, None, :] - np.asarray(scene.positions)[None]
    r = np.hypot(d[..., 0], d[..., 1])
    if cover is None:
        return np.ones_like(r), d, r
    hi = np.asarray(scene.max_range, float)
    if cover.altitude is not None:
        hi = np.minimum(hi, np.asarray(azacc.horizon_range(scene, cover.altitude)))
    lo = np.asarray(scene.min_range, float)
    if cover.transition == 0:
        return ((r >= lo) & (r <= hi)).astype(float), d, r
    w = cover.transition
    with np.errstate(over="ignore"):
        return 1 / (1 + np.exp(-(r - lo) / w)) / (1 + np.exp(-(hi - r) / w)), d, r


def conditioning(scene, points, cover):
    """cond K per point, K = Σ v n / σ_r² e eᵀ (eq. (8)): (kxx + kyy)² / det K, +inf if singular."""
    v, d, r = visibilities(scene, points, cover)
    e = d / np.maximum(r, 1e-300)[..., None]
    a = v * np.asarray(scene.n / scene.sigma_range**2)
    kxx, kxy, kyy = (np.sum(a * e[..., i] * e[..., j], -1) for i, j in ((0, 0), (0, 1), (1, 1)))
    det = kxx * kyy - kxy * kxy
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(det > 0, (kxx + kyy) ** 2 / np.where(det > 0, det, 1), np.inf)


def scan_instants_at(scene: azacc.Scene, point, period, window, phase):
    """The detection instants of rotating radars written out one by one, (times, radar): radar
    k's beam points north at φ_k + j T_k (j < ⌊window / T_k⌋) and reaches the target's azimuth
    a_k a fraction a_k / 2π later."""
    times, radar = [], []
    for k, (pk, tk, fk) in enumerate(zip(np.asarray(scene.positions), period, phase)):
        d = np.asarray(point) - pk
        azimuth = np.arctan2(d[0], d[1]) % (2 * np.pi)
        count = int(window // tk)
        times.append(fk + tk * (np.arange(count) + azimuth / (2 * np.pi)))
        radar.append(np.full(count, k))
    return np.concatenate(times), np.concatenate(radar)


def rounded_scenes(scene: azacc.Scene):
    """(float32 scene, float64 scene) of the same float32-rounded positions, σ's and counts."""
    fields = ("positions", "sigma_range", "sigma_azimuth", "n")
    as32 = {f: np.asarray(getattr(scene, f), np.float32) for f in fields}
    return azacc.Scene(**as32), azacc.Scene(**{f: v.astype(np.float64) for f, v in as32.items()})


def one_line_error(capsys, *args) -> str:
    """Run `azacc ARGS`: exit status 2 and one line on stderr, "azacc COMMAND: error: …"; returns it."""
    from azacc.cli import main

    assert main(list(args)) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("azacc "), err
    return err


def literal_crlb(scene, plots, truth, kinds, true, reports=None, sigma_report=None):
    """The Cramér–Rao bound of the biases (qM, qM) at the truth, by central differences of eq. (1)
    written here in plain NumPy: one straight leg per aircraft starting at the mean time of its
    plots, the biases `true` {kind: (M,)} of `kinds`. With `reports` (times (R,), aircraft (R,))
    and `sigma_report` km, the reference equation x(t) − report too: no bias, no time offset."""
    pos = np.asarray(scene.positions)
    sr, sa = np.asarray(scene.sigma_range)[plots.radar], np.asarray(scene.sigma_azimuth)[plots.radar]
    m, n_ac = scene.num_radars, len(truth.tracks)
    r_t, r_a = (np.zeros(0), np.zeros(0, int)) if reports is None else reports
    t_ref = np.array([plots.time[plots.aircraft == a].mean() for a in range(n_ac)])
    legs = []
    for a, track in enumerate(truth.tracks):
        v = (track.points[1] - track.points[0]) / (track.times[1] - track.times[0])
        legs.append(np.concatenate([track.position(t_ref[a]), v]))
    theta0 = np.concatenate([np.ravel(legs), np.concatenate([true[k] for k in kinds])])
    zero = np.zeros(m)

    def predict(theta):
        legs = theta[: 4 * n_ac].reshape(n_ac, 4)
        b = {k: theta[4 * n_ac + j * m : 4 * n_ac + (j + 1) * m] for j, k in enumerate(kinds)}
        k = plots.radar
        tau = plots.time - t_ref[plots.aircraft] - b.get("time", zero)[k]
        x = legs[plots.aircraft, :2] + legs[plots.aircraft, 2:] * tau[:, None]
        d = x - pos[k]
        rng = np.hypot(d[:, 0], d[:, 1]) * (1 + b.get("gain", zero)[k]) + b.get("range", zero)[k]
        az = np.arctan2(d[:, 0], d[:, 1]) + b.get("azimuth", zero)[k]
        xr = legs[r_a, :2] + legs[r_a, 2:] * (r_t - t_ref[r_a])[:, None]
        return np.concatenate([rng / sr, az / sa] + ([] if reports is None else [xr.ravel() / sigma_report]))

    step = np.maximum(1e-6, 1e-6 * np.abs(theta0))
    jac = np.empty((2 * len(plots) + 2 * r_t.size, theta0.size))
    for i in range(theta0.size):
        e = np.zeros_like(theta0)
        e[i] = step[i]
        jac[:, i] = (predict(theta0 + e) - predict(theta0 - e)) / (2 * step[i])
    scale = np.linalg.norm(jac, axis=0)
    cov = np.linalg.inv((jac / scale).T @ (jac / scale)) / np.outer(scale, scale)
    q = len(kinds) * m
    return cov[-q:, -q:]
