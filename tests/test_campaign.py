"""optimise_zones: several zones pooled, against exhaustive search with a plain eq. (5) written
here; honest values; identifiability and coverage; weights; errors; the CLI."""

import argparse
import json
import math

import numpy as np
import pytest

import azacc
from azacc._design.campaign import optimise_zones, zone_starts, zones_criterion, zones_seen

FL300_KM = 300 * 100 * 0.3048 / 1000  # 9.144 km


def plain_zone_information(scene, point, kinds, altitude=None, weight=1.0):
    """The bias information of one zone from eq. (5), literally: two instants t = ±1 s per radar
    (half its count each, so that every radar's mean instant is 0, eq. 7), the state
    y = (x_0, v, biases) with one column per (kind, radar), kind-major; the track eliminated by
    the Schur complement. A radar that does not see the point (sharp coverage, the 4/3-Earth
    horizon) contributes nothing; returns (information, which radars see)."""
    pos = np.asarray(scene.positions)
    sr, sa, n = (np.asarray(a) for a in (scene.sigma_range, scene.sigma_azimuth, scene.n))
    m, q = pos.shape[0], len(kinds)
    limit = np.asarray(scene.max_range, dtype=float).copy()
    if altitude is not None:
        kr = 2 * (4 / 3) * 6371.0
        limit = np.minimum(limit, np.sqrt(kr * np.asarray(scene.height)) + np.sqrt(kr * altitude))
    low = np.asarray(scene.min_range, dtype=float)
    f = np.zeros((4 + q * m, 4 + q * m))
    seen = np.zeros(m, bool)
    for k in range(m):
        d = np.asarray(point, float) - pos[k]
        r = math.hypot(*d)
        if not (low[k] <= r <= limit[k]):
            continue
        seen[k] = True
        e1 = d / r
        e2 = np.array([e1[1], -e1[0]])
        w = np.outer(e1, e1) / sr[k] ** 2 + np.outer(e2, e2) / (r * sa[k]) ** 2
        columns = {"azimuth": r * e2, "range": e1, "gain": r * e1}
        for t in (-1.0, 1.0):
            c = np.zeros((2, 4 + q * m))
            c[:, :2] = np.eye(2)
            c[:, 2:4] = t * np.eye(2)
            for j, kind in enumerate(kinds):
                c[:, 4 + j * m + k] = columns[kind]
            f += weight * n[k] / 2 * c.T @ w @ c
    if seen.sum() < 2:
        return np.zeros((q * m, q * m)), seen
    return f[4:, 4:] - f[4:, :4] @ np.linalg.solve(f[:4, :4], f[:4, 4:]), seen


def plain_criterion(scene, zones, kinds, kind=None, worst=False, radar=None, altitude=None, weights=None):
    """(criterion, condition number) of the pooled covariance, from `plain_zone_information`: +inf
    when a radar sees no zone or the pooled information is singular (its smallest eigenvalue,
    scaled by the diagonal, at rounding level)."""
    m, q = scene.num_radars, len(kinds)
    weights = np.ones(len(zones)) if weights is None else np.asarray(weights, float)
    total, seen = np.zeros((q * m, q * m)), np.zeros(m, bool)
    for z, w in zip(zones, weights):
        info, s = plain_zone_information(scene, z, kinds, altitude, w)
        total, seen = total + info, seen | s
    if not seen.all():
        return math.inf, 1.0
    d = 1 / np.sqrt(np.diag(total))
    eigenvalues = np.linalg.eigvalsh(total * d[:, None] * d[None, :])
    if eigenvalues.min() < 1e-10:
        return math.inf, 1.0
    variances = np.diag(np.linalg.inv(total))
    j = kinds.index(kind or kinds[0])
    block = variances[j * m : (j + 1) * m]
    if radar is not None:
        value = math.sqrt(block[radar])
    else:
        value = math.sqrt(block.max()) if worst else math.sqrt(block.sum())
    return value, eigenvalues.max() / eigenvalues.min()


def plain_expected(*args, **kwargs):
    """`plain_criterion` as a `pytest.approx` whose tolerance comes from the conditioning: both
    implementations invert the pooled information, each to a relative error of a few κ ε (κ the
    condition number of the diagonally scaled information, ε float64's); 64 κ ε bounds both."""
    value, condition = plain_criterion(*args, **kwargs)
    return pytest.approx(value, rel=1e-12 + 64 * condition * np.finfo(np.float64).eps)


@pytest.fixture(scope="module")
def novosibirsk():
    return azacc.scenarios.builtin("novosibirsk").scene


@pytest.fixture(scope="module")
def siberia():
    return azacc.scenarios.builtin("west_siberia")


NOVOSIBIRSK_BOX = (-60.0, 260.0, -60.0, 420.0)
KINDS_AR = ("azimuth", "range")


@pytest.fixture(scope="module")
def two_zones(novosibirsk):
    return optimise_zones(novosibirsk, NOVOSIBIRSK_BOX, 2, KINDS_AR, starts=16)


@pytest.mark.slow
def test_two_zones_beat_exhaustive_search(novosibirsk, two_zones):
    """Every pair of nodes of a 17 × 25 grid over the box (20 km apart), each pair's informations summed by the
    plain eq. (5): the optimiser's zones are at least as good as the best pair (its optimum is
    continuous, the grid's is not), and their value is the plain criterion at them."""
    m = novosibirsk.num_radars
    xs = np.linspace(*NOVOSIBIRSK_BOX[:2], 17)  # the box's edges are nodes: optima lie on them
    ys = np.linspace(*NOVOSIBIRSK_BOX[2:], 25)
    nodes = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    pos = np.asarray(novosibirsk.positions)
    nodes = nodes[np.hypot(*(nodes[:, None] - pos[None]).transpose(2, 0, 1)).min(1) > 1]  # none on a radar
    infos = np.stack([plain_zone_information(novosibirsk, p, KINDS_AR)[0] for p in nodes])
    i, j = np.triu_indices(len(nodes), 1)
    pooled = infos[i] + infos[j]
    d = 1 / np.sqrt(np.einsum("pii->pi", pooled))
    lowest = np.linalg.eigvalsh(pooled * d[:, :, None] * d[:, None, :])[:, 0]
    variances = np.einsum("pii->pi", np.linalg.inv(pooled))[:, :m]
    values = np.where(lowest > 1e-10, np.sqrt(variances.sum(-1)), np.inf)
    best = int(np.argmin(values))
    assert np.isfinite(values[best])
    assert two_zones.value <= values[best] * (1 + 1e-9)
    assert two_zones.value == plain_expected(novosibirsk, two_zones.zones, KINDS_AR)
    # The 20 km grid resolves the optimum: its best pair is within 0.1 % of the optimiser's
    # (7e-5 measured), so both found the same optimum.
    assert values[best] <= two_zones.value * (1 + 1e-3)
    assert two_zones.zones.shape == (2, 2) and two_zones.success


@pytest.mark.slow
def test_reported_values_are_exact_per_start(novosibirsk, two_zones):
    """Every start's value is the exact criterion at its zones (the library's and the plain one),
    the reported start is the best, and the covariance is the pooled covariance."""
    for zones, value in zip(two_zones.zones_per_start, two_zones.values):
        assert value == pytest.approx(zones_criterion(novosibirsk, zones, KINDS_AR), rel=1e-12)
        assert value == plain_expected(novosibirsk, zones, KINDS_AR)
    assert two_zones.value == np.min(two_zones.values)
    np.testing.assert_allclose(
        two_zones.covariance,
        np.asarray(azacc.pooled_covariance(novosibirsk, two_zones.zones, KINDS_AR)),
        rtol=1e-12,
    )
    sig = two_zones.sigmas()
    assert two_zones.value == pytest.approx(math.sqrt(np.sum(sig["azimuth"] ** 2)), rel=1e-12)
    assert np.isfinite(two_zones.history).all()
    assert two_zones.history.shape[1] == 16


@pytest.mark.slow
def test_worst_and_one_radar(novosibirsk, two_zones):
    # Radars blind within 10 km, as real ones are: on top of a radar the frozen geometry rewards
    # a zone for its vanishing cross-range error r σ_A, and the worst range σ's optimum sits
    # there (metres from radars B and D), where the information is a difference of 1/r² terms.
    blind = novosibirsk.replace(min_range=np.full(novosibirsk.num_radars, 10.0))
    worst = optimise_zones(blind, NOVOSIBIRSK_BOX, 2, KINDS_AR, "worst:range", starts=8)
    assert worst.kind == "range" and worst.worst
    assert worst.value == pytest.approx(np.max(worst.sigmas()["range"]), rel=1e-12)
    assert worst.value == plain_expected(blind, worst.zones, KINDS_AR, "range", worst=True)
    # The worst radar's range σ at the zones chosen for it is no worse than at the azimuth optimum.
    at_azimuth_optimum = zones_criterion(blind, two_zones.zones, KINDS_AR, "worst:range")
    assert worst.value <= at_azimuth_optimum * (1 + 1e-9)
    one = optimise_zones(novosibirsk, NOVOSIBIRSK_BOX, 2, KINDS_AR, radar="C", starts=8)
    c = novosibirsk.index("C")
    assert one.radar == c
    assert one.value == plain_expected(novosibirsk, one.zones, KINDS_AR, radar=c)
    assert one.value <= two_zones.sigmas()["azimuth"][c] * (1 + 1e-9)


@pytest.mark.slow
def test_weights_count_as_repeated_zones(novosibirsk):
    a, b = (60.0, 150.0), (180.0, 260.0)
    weighted = zones_criterion(novosibirsk, [a, b], KINDS_AR, weights=[2.0, 1.0])
    assert weighted == pytest.approx(zones_criterion(novosibirsk, [a, a, b], KINDS_AR), rel=1e-12)
    assert weighted == plain_expected(novosibirsk, [a, b], KINDS_AR, weights=[2, 1])
    assert weighted < zones_criterion(novosibirsk, [a, b], KINDS_AR)
    # 16 starts, as `two_zones`: the weights are traced, so its compiled programs serve this too.
    result = optimise_zones(novosibirsk, NOVOSIBIRSK_BOX, 2, KINDS_AR, weights=[3.0, 1.0], starts=16)
    np.testing.assert_array_equal(result.weights, [3.0, 1.0])
    assert result.value == plain_expected(novosibirsk, result.zones, KINDS_AR, weights=[3, 1])


@pytest.mark.slow
def test_one_zone_on_a_coverage_network_is_seen_by_every_radar(siberia):
    """FL300 over West Siberia: the optimiser never prefers a point for being out of a radar's
    sight (there the pooled criterion is +inf): every start with a finite value sees all."""
    scene = siberia.scene
    result = optimise_zones(scene, siberia.map["region"], 1, altitude=FL300_KM, starts=8)
    assert np.isfinite(result.value)
    for zones, value in zip(result.zones_per_start, result.values):
        seen = plain_zone_information(scene, zones[0], ("azimuth",), FL300_KM)[1]
        assert np.isfinite(value) == seen.all()
        assert value == plain_expected(scene, zones, ("azimuth",), altitude=FL300_KM)
    assert zones_seen(scene, result.zones, FL300_KM).all()


@pytest.mark.slow
def test_three_zones_identify_azimuth_range_and_gain(siberia):
    """The issue's case: three zones for azimuth + range + gain chosen automatically, every radar
    seen, from at least two ranges each (a gain needs them), every σ finite."""
    scene = siberia.scene
    kinds = ("azimuth", "range", "gain")
    result = optimise_zones(scene, siberia.map["region"], 3, kinds, altitude=FL300_KM, starts=16)
    assert np.isfinite(result.value) and result.success
    assert all(np.isfinite(s).all() for s in result.sigmas().values())
    seen = np.stack([plain_zone_information(scene, z, kinds, FL300_KM)[1] for z in result.zones])
    np.testing.assert_array_equal(seen, result.seen)
    assert (seen.sum(0) >= 2).all()
    ranges = np.hypot(*(result.zones[:, None, :] - np.asarray(scene.positions)[None]).transpose(2, 0, 1))
    for k in range(scene.num_radars):
        r = ranges[seen[:, k], k]
        assert r.max() - r.min() > 1.0  # km: not one range
    assert result.value == plain_expected(scene, result.zones, kinds, altitude=FL300_KM)


@pytest.mark.slow
def test_a_start_that_misses_a_radar_is_never_best_with_a_finite_value(siberia):
    scene = siberia.scene
    box = siberia.map["region"]
    klp = scene.index("KLP")
    blind = np.array([[100.0, -200.0], [200.0, -150.0]])  # both beyond KLP's 400 km
    good = np.array([[40.0, 110.0], [140.0, 25.0]])
    assert not plain_zone_information(scene, blind[0], ("azimuth",), FL300_KM)[1][klp]
    assert not plain_zone_information(scene, blind[1], ("azimuth",), FL300_KM)[1][klp]
    # Four starts (two blind to KLP, two that see it), as many as `lost` below: one compiled
    # program serves both runs.
    initial = np.stack([blind, good, blind[::-1], good[::-1]])
    result = optimise_zones(scene, box, 2, altitude=FL300_KM, initial_zones=initial, max_steps=20)
    for zones, value in zip(result.zones_per_start, result.values):
        seen = zones_seen(scene, zones, FL300_KM).any(0)
        assert np.isfinite(value) == seen.all()
    assert np.isfinite(result.value) and result.seen.any(0).all()
    # A box from which KLP is never seen: +inf, not converged to a finite lie, and no NaN.
    south = (0.0, 250.0, -250.0, -120.0)
    lost = optimise_zones(scene, south, 2, altitude=FL300_KM, starts=4, max_steps=30)
    assert lost.value == math.inf and not lost.success
    assert np.isinf(lost.values).all()
    assert np.isfinite(lost.zones_per_start).all() and not np.isnan(lost.history).any()
    assert not lost.seen[:, klp].any()
    assert lost.sigmas()["azimuth"][klp] == math.inf


@pytest.mark.slow
def test_time_offsets_with_a_reference_and_one_velocity_per_zone(novosibirsk):
    """Time offsets are seen only through the aircraft's motion, and a common one only with a
    reference sensor: with one, two zones flown east and north are identifiable, and the value is
    the library's pooled covariance at the zones."""
    reference = azacc.Reference(0.05, 30.0)
    velocity = np.array([[0.2, 0.0], [0.0, 0.2]])  # km/s
    kinds = ("azimuth", "time")
    result = optimise_zones(
        novosibirsk, NOVOSIBIRSK_BOX, 2, kinds, "time", velocity=velocity, reference=reference, starts=4
    )
    cov = np.asarray(azacc.pooled_covariance(novosibirsk, result.zones, kinds, velocity, reference))
    m = novosibirsk.num_radars
    assert np.isfinite(result.value)
    assert result.value == pytest.approx(math.sqrt(np.trace(cov[m:, m:])), rel=1e-12)
    without = zones_criterion(novosibirsk, result.zones, kinds, "time", velocity=velocity)
    assert without == math.inf  # a common time offset is a translation of every track


@pytest.mark.slow
def test_float32(novosibirsk):
    """A float32 scene is optimised in float32: its zones' value, recomputed in float64, lies
    within 1e-4 of the float64 optimiser's (float32's ε ≈ 1.2e-7 times the ~10³ condition of the
    pooled information's inversion), and its own reported value within 1e-4 of that."""
    import jax

    scene32 = jax.tree.map(lambda a: a.astype(np.float32) if hasattr(a, "astype") else a, novosibirsk)
    r32 = optimise_zones(scene32, NOVOSIBIRSK_BOX, 2, KINDS_AR, starts=4, max_steps=60)
    r64 = optimise_zones(novosibirsk, NOVOSIBIRSK_BOX, 2, KINDS_AR, starts=4, max_steps=60)
    assert r32.zones.dtype == np.float32
    again = zones_criterion(novosibirsk, r32.zones.astype(np.float64), KINDS_AR)
    assert again == pytest.approx(r64.value, rel=1e-4)
    assert r32.value == pytest.approx(again, rel=1e-4)


@pytest.mark.slow
def test_a_start_on_a_radar_gives_no_nan(novosibirsk):
    """A zone exactly on radar A (the criterion +inf there) is a finite, NaN-free start: the
    optimiser leaves it and reports an exact, finite value. The start on the radar is run beside
    three Halton starts (four, as `test_float32`'s, whose compiled programs serve this too; the
    starts are independent) and asserted on by itself."""
    start = np.array([[0.0, 0.0], [150.0, 200.0]])
    assert zones_criterion(novosibirsk, start, KINDS_AR) == math.inf
    others = zone_starts(NOVOSIBIRSK_BOX, 2, 3, None)
    initial = np.concatenate([start[None], others])
    result = optimise_zones(novosibirsk, NOVOSIBIRSK_BOX, 2, KINDS_AR, initial_zones=initial, max_steps=60)
    assert np.isfinite(result.history).all() and np.isfinite(result.zones_per_start).all()
    assert np.isfinite(result.values[0])
    assert result.values[0] == plain_expected(novosibirsk, result.zones_per_start[0], KINDS_AR)
    assert result.value == plain_expected(novosibirsk, result.zones, KINDS_AR)


@pytest.mark.slow
def test_random_starts_repeat_with_the_key(novosibirsk):
    import jax.random as jr

    a = optimise_zones(novosibirsk, NOVOSIBIRSK_BOX, 2, KINDS_AR, starts=4, key=jr.key(3), max_steps=20)
    b = optimise_zones(novosibirsk, NOVOSIBIRSK_BOX, 2, KINDS_AR, starts=4, key=jr.key(3), max_steps=20)
    np.testing.assert_array_equal(a.zones_per_start, b.zones_per_start)
    lo, hi = np.array(NOVOSIBIRSK_BOX)[[0, 2]], np.array(NOVOSIBIRSK_BOX)[[1, 3]]
    assert ((a.zones_per_start >= lo - 1e-9) & (a.zones_per_start <= hi + 1e-9)).all()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(count=0), "count must be a whole number ≥ 1"),
        (dict(count=2.5), "count must be a whole number ≥ 1"),
        (dict(starts=0), "starts must be a whole number ≥ 1"),
        (dict(bounds=(1, 0, 0, 1)), "xmin < xmax"),
        (dict(weights=[1.0]), "weights must be 2 finite count multipliers > 0"),
        (dict(weights=[1.0, -1.0]), "weights must be 2 finite count multipliers > 0"),
        (dict(criterion="gain"), "not among the biases asked"),
        (dict(criterion="best"), "criterion must be J"),
        (dict(criterion="worst:"), "criterion must be J"),
        (dict(criterion="worst", radar="A"), "do not also name radar"),
        (dict(radar="Z"), "Z"),
        (dict(biases=("azimuth", "time")), "needs the aircraft's velocity"),
        (dict(biases="azimuth,time", velocity=np.zeros((3, 2))), r"velocity must have shape \(2,\)"),
        (dict(biases="azimuth,warp"), "unknown bias kind 'warp'"),
        (dict(initial_zones=np.full((1, 2, 2), 1e4)), "initial_zones must lie in the bounds"),
        (dict(initial_zones=np.zeros((1, 3, 2))), r"initial_zones must be finite, of shape \(starts, 2, 2\)"),
        (dict(transition=-1.0), "transition must be a width ≥ 0 km"),
    ],
)
def test_errors_say_what_is_wrong(novosibirsk, kwargs, match):
    args = dict(bounds=NOVOSIBIRSK_BOX, count=2)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        optimise_zones(novosibirsk, args.pop("bounds"), args.pop("count"), **args)


def _cli(argv):
    from azacc.cli import zones

    root = argparse.ArgumentParser()
    sub = root.add_subparsers(dest="command")
    osub = sub.add_parser("optimise").add_subparsers(dest="target")
    zones.add_parser(osub)
    return zones.run(root.parse_args(["optimise", "zones", *argv]))


@pytest.mark.slow
def test_cli_json(siberia, tmp_path, capsys):
    """The JSON and the text of one question (two kinds, the worst radar's azimuth σ), so that
    the second call runs the programs the first compiled."""
    figure = tmp_path / "zones.png"
    argv = ["--scenario", "west_siberia", "--count", "2", "--flight-level", "300", "--starts", "4"]
    argv += ["--biases", "azimuth,range", "--criterion", "worst"]
    assert _cli([*argv, "--json", "--plot", str(figure)]) == 0
    out = json.loads(capsys.readouterr().out)
    scene = siberia.scene
    zones = np.array(out["zones_km"])
    assert zones.shape == (2, 2)
    value = zones_criterion(scene, zones, KINDS_AR, criterion="worst", altitude=FL300_KM)
    assert np.isfinite(value) and out["value"] == pytest.approx(value, rel=1e-12)
    assert out["biases"] == list(KINDS_AR)
    assert out["value_display"] == pytest.approx(math.degrees(value), rel=1e-12)
    assert out["display_unit"] == "deg" and out["criterion"]["worst"]
    sigma = {name: out["sigmas"][name]["azimuth"]["value"] for name in scene.names}
    assert out["weakest_radar"] == max(sigma, key=sigma.get)
    assert max(sigma.values()) == pytest.approx(value, rel=1e-12)
    lat, lon = siberia.plane.to_geodetic(zones)
    np.testing.assert_allclose(np.array(out["zones_lat_lon_deg"]), np.stack([lat, lon], -1), rtol=1e-12)
    seen = zones_seen(scene, zones, FL300_KM)
    assert out["seen_by"] == [[scene.names[k] for k in np.flatnonzero(row)] for row in seen]
    assert len(out["starts"]) == 4 and figure.exists() and out["figures"] == [str(figure)]
    assert _cli(argv) == 0
    text = capsys.readouterr().out
    assert "zone 2:" in text and "σ range, m" in text and "weakest radar for azimuth" in text


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--radar", "XYZ"], "--radar: unknown radar 'XYZ'"),
        (["--criterion", "gain"], "not among the biases asked"),
        (["--count", "0"], "--count must be a whole number ≥ 1"),
        (["--plot", "zones.gif"], r"--plot must name a \.png, \.svg or \.pdf file"),
    ],
)
def test_cli_errors(argv, match):
    from azacc.cli.common import CLIError

    with pytest.raises(CLIError, match=match):
        _cli(argv)


def test_halton_starts_are_consecutive_sets():
    from azacc._design.campaign import zone_starts
    from azacc._design.constraints import halton

    starts = zone_starts((0.0, 10.0, -5.0, 5.0), 3, 4, None)
    expected = np.array([0.0, -5.0]) + np.array([10.0, 10.0]) * halton(12, 2)
    np.testing.assert_allclose(starts.reshape(12, 2), expected, rtol=0, atol=1e-12)
    assert starts.shape == (4, 3, 2)


@pytest.mark.slow
def test_cli_through_azacc_main(novosibirsk, capsys):
    from azacc.cli import main

    # Four starts, as `test_float32`'s on the same scene and question: its programs serve this.
    argv = ["optimise", "zones", "--count", "2", "--biases", "azimuth,range", "--starts", "4", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    value = zones_criterion(novosibirsk, np.array(out["zones_km"]), KINDS_AR)
    assert np.isfinite(value) and out["value"] == pytest.approx(value, rel=1e-12)
    assert out["biases"] == list(KINDS_AR) and out["zones_lat_lon_deg"] is None


def exhaustive_pairs(scene, box, kinds, nodes_per_side: int):
    """The best pair of nodes of a grid over the box (edges included), a node paired with itself
    included (a zone observed twice), by the plain eq. (5): (value, the pair)."""
    m = scene.num_radars
    xs, ys = np.linspace(*box[:2], nodes_per_side), np.linspace(*box[2:], nodes_per_side)
    nodes = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    pos = np.asarray(scene.positions)
    nodes = nodes[np.hypot(*(nodes[:, None] - pos[None]).transpose(2, 0, 1)).min(1) > 1]
    infos = np.stack([plain_zone_information(scene, p, kinds)[0] for p in nodes])
    i, j = np.triu_indices(len(nodes), 0)
    pooled = infos[i] + infos[j]
    diagonal = np.einsum("pii->pi", pooled)
    values = np.full(len(i), np.inf)
    usable = (diagonal > 0).all(-1)
    d = 1 / np.sqrt(diagonal[usable])
    lowest = np.linalg.eigvalsh(pooled[usable] * d[:, :, None] * d[:, None, :])[:, 0]
    variances = np.einsum("pii->pi", np.linalg.inv(pooled[usable]))[:, :m]
    values[usable] = np.where(lowest > 1e-10, np.sqrt(variances.sum(-1)), np.inf)
    best = int(np.argmin(values))
    return values[best], nodes[[i[best], j[best]]]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 14])
def test_coincident_and_boundary_optima_are_found(seed):
    """Random 4-radar scenes of our own where the best pair of a 20 km grid is one node twice
    (seeds 0, 1, 14: a zone observed twice; 0 on the box's edge) or has a zone on the edge
    (seed 2): the optimiser's pair is at least as good (its optimum is continuous, the grid's is
    not). Before coincident and edge starts it was 0.02–0.17 % worse on seeds 0, 1 and 2."""
    from .helpers import random_scene

    box = (-200.0, 200.0, -200.0, 200.0)
    scene = random_scene(np.random.default_rng(seed), 4, 150.0)
    grid_value, pair = exhaustive_pairs(scene, box, ("azimuth",), 21)
    if seed != 2:
        assert np.array_equal(pair[0], pair[1])  # the scene is degenerate, as chosen
    result = optimise_zones(scene, box, 2, "azimuth", starts=16)
    assert result.value <= grid_value * (1 + 1e-9)
    assert result.value == plain_expected(scene, result.zones, ("azimuth",))
