"""Estimation as a reduction over chunks: chunks in memory, spilled to disk, read from files and
held on a Dask cluster all give the estimate of the same plots in one piece."""

import json
import math

import jax
import numpy as np
import pytest

import azacc

BIASES = {"azimuth": np.radians([0.1, -0.05, 0.08, 0.02]), "range": np.array([0.12, -0.05, 0.0, 0.04])}
KINDS = ("azimuth", "range")


@pytest.fixture(scope="module")
def scene():
    return azacc.scenarios.novosibirsk()


@pytest.fixture(scope="module")
def archive(scene):
    """Nine aircraft with 2 % gross plots, sorted by aircraft; cut into three chunks at aircraft
    boundaries (a track never spans two chunks), the last with one radar's plots only."""
    rng = np.random.default_rng(5)
    tracks = [
        azacc.Track.straight(
            rng.uniform([-50, 0], [250, 400]), 0.2 * np.array([math.sin(h), math.cos(h)]), 600.0
        )
        for h in rng.uniform(0, 2 * math.pi, 9)
    ]
    sensors = azacc.Sensors.make(scene, scan_period=[5, 5, 10, 10], phase=[0, 1, 2, 3], p_detect=0.9)
    plots, truth = azacc.simulate(
        jax.random.key(11), scene, tracks, BIASES, sensors, outlier_probability=0.02
    )
    order = np.argsort(plots.aircraft, kind="stable")
    plots = plots.select(order)
    outlier = np.asarray(truth.outlier)[order]
    cuts = np.searchsorted(plots.aircraft, [3, 6])
    pieces = [plots.select(slice(a, b)) for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(plots)])]
    # A fourth chunk: one aircraft that only the first radar saw (it adds its legs, not the radars').
    lone = pieces[0].select(pieces[0].radar == 0)
    return plots, outlier, pieces, lone


@pytest.fixture(scope="module")
def whole(archive, scene):
    plots, *_ = archive
    return azacc.estimate_biases(plots, scene, biases=KINDS, leg_duration=300.0)


def _assert_same(chunked, whole):
    """Estimates within 1e-9 of their σ, the same σ's, plots rejected, χ² and degrees of freedom."""
    assert chunked.kinds == whole.kinds and chunked.names == whole.names
    assert np.max(np.abs(chunked.biases - whole.biases) / whole.std) < 1e-9
    np.testing.assert_allclose(chunked.std, whole.std, rtol=1e-9)
    np.testing.assert_array_equal(chunked.outliers, whole.outliers)
    assert chunked.dof == whole.dof and chunked.chi2 == pytest.approx(whole.chi2, rel=1e-9)
    np.testing.assert_array_equal(chunked.plots_used, whole.plots_used)
    np.testing.assert_allclose(chunked.legs, whole.legs, rtol=1e-9, atol=1e-9)
    assert chunked.rounds == whole.rounds and chunked.converged == whole.converged


def test_the_whole_recording_finds_the_gross_plots(archive, whole):
    plots, outlier, *_ = archive
    assert outlier.sum() >= 5
    flagged = np.zeros(len(plots), bool)
    flagged[whole.outliers] = True
    assert np.all(flagged[outlier])
    assert whole.rounds >= 2  # the gate changed the plots in use at least once
    assert np.all(np.abs(whole.biases - np.concatenate([BIASES[k] for k in KINDS])) < 4.5 * whole.std)


@pytest.mark.parametrize("spill", [True, False, "directory"])
def test_chunks_give_the_estimate_of_the_whole(archive, whole, scene, spill, tmp_path):
    _, _, pieces, _ = archive
    where = tmp_path / "spill" if spill == "directory" else spill
    if spill == "directory":
        where.mkdir()
    chunked = azacc.estimate_biases(pieces, scene, biases=KINDS, leg_duration=300.0, spill=where)
    if spill == "directory":
        assert list(where.iterdir()) == []  # the spilled chunks are removed with the estimate
    _assert_same(chunked, whole)
    assert chunked.plot_leg is None and chunked.residuals is None  # they would hold the archive
    assert [c.plots for c in chunked.chunks] == [len(p) for p in pieces]
    assert sum(c.used for c in chunked.chunks) == sum(chunked.plots_used)
    assert sum(c.outlier_rows.size for c in chunked.chunks) == whole.outliers.size
    assert chunked.span == pytest.approx((archive[0].time.min(), archive[0].time.max()))


def test_a_chunk_of_one_radar_adds_its_legs(archive, scene):
    """A chunk whose aircraft only one radar saw adds legs and plots but no radar of its own: the
    estimate is that of all chunks in one piece (concatenated, aircraft kept apart)."""
    _, _, pieces, lone = archive
    chunks = [*pieces, lone]
    one = azacc.Plots(
        *(np.concatenate([getattr(p, f) for p in chunks]) for f in ("time", "radar", "range", "azimuth")),
        aircraft=np.concatenate([p.aircraft + 100 * i for i, p in enumerate(chunks)]),
        names=scene.names,
        aircraft_ids=tuple(str(i) for i in range(100 * len(chunks))),
    )
    whole = azacc.estimate_biases(one, scene, biases=KINDS, leg_duration=300.0)
    _assert_same(azacc.estimate_biases(chunks, scene, biases=KINDS, leg_duration=300.0), whole)


def test_each_chunk_reports_its_share_of_every_bias(archive, scene):
    """A chunk whose aircraft one radar alone saw is fitted but adds no azimuth information (a
    rotated straight leg is a straight leg): its share is 0, it is not `informative`, and the σ's
    are those without it. The shares sum to 1 and agree with the pieces' own informations."""
    _, _, pieces, lone = archive
    kinds = ("azimuth",)
    est = azacc.estimate_biases([*pieces, lone], scene, biases=kinds, leg_duration=300.0)
    assert [c.informative for c in est.chunks] == [True, True, True, False]
    assert est.chunks[3].used == len(lone) - est.chunks[3].outlier_rows.size > 0  # fitted all the same
    assert np.abs(est.chunks[3].share).max() < 1e-12
    assert [int(c.radar_used.sum()) for c in est.chunks] == [c.used for c in est.chunks]
    np.testing.assert_array_equal(sum(c.radar_used for c in est.chunks), est.plots_used)
    np.testing.assert_allclose(sum(c.share for c in est.chunks), 1.0, atol=1e-12)
    without = azacc.estimate_biases(pieces, scene, biases=kinds, leg_duration=300.0)
    np.testing.assert_allclose(est.std, without.std, rtol=1e-9)
    # An independent reference: each piece's information from its own fit, I_f = P_f⁻¹, and the
    # shares (P I_f P)_ii / P_ii of their sum. The pieces' fits are linearised at their own
    # estimates (within a σ of the joint one), which moves the shares by well under 1e-2.
    infos = [
        np.linalg.inv(azacc.estimate_biases(p, scene, biases=kinds, leg_duration=300.0).covariance)
        for p in pieces
    ]
    joint = np.linalg.inv(sum(infos))
    for chunk, info in zip(est.chunks, infos):
        reference = np.diag(joint @ info @ joint) / np.diag(joint)
        np.testing.assert_allclose(chunk.share.ravel(), reference, atol=1e-2)
    # Range offsets bend a straight leg: the lone radar's plots then say a little about them.
    both = azacc.estimate_biases([*pieces, lone], scene, biases=KINDS, leg_duration=300.0)
    assert both.chunks[3].informative and 1e-6 < both.chunks[3].share[1, 0] < 1e-2
    np.testing.assert_allclose(sum(c.share for c in both.chunks), 1.0, atol=1e-12)


def test_cli_says_which_files_add_no_bias_information(archive, scene, tmp_path, capsys):
    from azacc.cli import main

    _, _, pieces, lone = archive
    for i, p in enumerate([*pieces, lone]):
        p.to_csv(tmp_path / f"day{i}.csv")
    names = [str(tmp_path / f"day{i}.csv") for i in range(4)]
    listed = _cli_json(capsys, ["estimate", *names, "--json"])
    assert [f["informative"] for f in listed["files"]] == [True, True, True, False]
    assert max(listed["files"][3]["share"]["azimuth"].values()) < 1e-12
    assert sum(f["share"]["azimuth"]["A"] for f in listed["files"]) == pytest.approx(1.0, abs=1e-12)
    assert main(["estimate", *names]) == 0
    out = capsys.readouterr().out
    used = [f["used"] for f in listed["files"]]
    assert f"biases from {sum(used[:3]):,} plots in 3 of 4 files" in out
    assert f"; {used[3]:,} plots of 1 file fit only their own legs" in out
    # The table's plots column counts the plots the biases come from, as the line above does.
    rows = [row.split() for row in out.splitlines() if row.split()[:1] in ([n] for n in scene.names)]
    assert sum(int(row[3]) for row in rows) == sum(used[:3])
    (line,) = [row for row in out.splitlines() if row.startswith(f"  {names[3]}: ")]
    assert line.endswith("adds no bias information (its legs absorb it: one radar alone saw each)")
    assert all("no bias information" not in row for row in out.splitlines() if names[0] in row)


def test_plot_files_are_read_as_chunks(archive, scene, tmp_path):
    """Files named by a glob, read one at a time: the estimate of the same plots read in memory,
    outliers by file and row."""
    _, _, pieces, _ = archive
    for i, p in enumerate(pieces):
        p.to_csv(tmp_path / f"day{i}.csv")
    files = azacc.plot_files(str(tmp_path / "day*.csv"), scene.names)
    assert [f.path.name for f in files] == ["day0.csv", "day1.csv", "day2.csv"]
    read = [f() for f in files]
    chunked = azacc.estimate_biases(files, scene, biases=KINDS, leg_duration=300.0)
    _assert_same(chunked, azacc.estimate_biases(read, scene, biases=KINDS, leg_duration=300.0, spill=False))
    assert [c.label for c in chunked.chunks] == [str(f.path) for f in files]
    offsets = np.r_[0, np.cumsum([len(r) for r in read])[:-1]]
    for c, r, o in zip(chunked.chunks, read, offsets):
        mine = chunked.outliers[(chunked.outliers >= o) & (chunked.outliers < o + len(r))] - o
        np.testing.assert_array_equal(c.outlier_rows, r.row[mine])  # CSV rows, header = 1


def test_plot_files_errors(scene, tmp_path):
    with pytest.raises(azacc.PlotFileError, match="matches no file"):
        azacc.plot_files(str(tmp_path / "*.csv"), scene.names)
    with pytest.raises(azacc.PlotFileError, match="no such plot file"):
        azacc.plot_files(tmp_path / "missing.csv", scene.names)
    with pytest.raises(ValueError, match="empty"):
        azacc.estimate_biases([], scene)


@pytest.mark.slow
def test_chunks_on_a_local_dask_cluster_of_processes(archive, whole, scene):
    """Two worker processes (started with float64 JAX) hold the chunks; the estimate is the one in
    memory."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, env={"JAX_ENABLE_X64": "1"}
    ) as cluster, distributed.Client(cluster) as client:  # fmt: skip
        chunked = azacc.estimate_biases(archive[2], scene, biases=KINDS, leg_duration=300.0, client=client)
    _assert_same(chunked, whole)


def _cli_json(capsys, argv):
    from azacc.cli import main

    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_cli_estimates_an_archive_of_files(archive, scene, tmp_path, capsys):
    """`azacc estimate FILE FILE ...` and a quoted glob: one fit, the library's, outliers by file."""
    _, _, pieces, _ = archive
    for i, p in enumerate(pieces):
        p.to_csv(tmp_path / f"day{i}.csv")
    names = [str(tmp_path / f"day{i}.csv") for i in range(3)]
    files = azacc.plot_files(names, scene.names)
    library = azacc.estimate_biases(files, scene, biases=KINDS, leg_duration=300.0)
    options = ["--biases", "azimuth,range", "--leg-duration", "300", "--json"]
    listed = _cli_json(capsys, ["estimate", *names, *options])
    globbed = _cli_json(capsys, ["estimate", str(tmp_path / "day*.csv"), *options])
    assert listed == globbed
    for k, n in enumerate(scene.names):
        assert listed["biases"][n]["azimuth_deg"] == pytest.approx(
            math.degrees(library.value("azimuth")[k]), rel=1e-12
        )
        assert listed["biases"][n]["range_m"] == pytest.approx(1e3 * library.value("range")[k], rel=1e-9)
    assert [f["file"] for f in listed["files"]] == names
    assert [f["outlier_rows"] for f in listed["files"]] == [c.outlier_rows.tolist() for c in library.chunks]
    from azacc.cli import main

    assert main(["estimate", *names, "--biases", "azimuth,range", "--leg-duration", "300"]) == 0
    out = capsys.readouterr().out
    assert "in 3 of 3 files" in out and all(f"{n}: " in out for n in names)
    assert "no bias information" not in out and "fit only their own legs" not in out


@pytest.mark.slow
def test_cli_workers_give_the_sequential_estimate(archive, tmp_path, capsys):
    _, _, pieces, _ = archive
    for i, p in enumerate(pieces):
        p.to_csv(tmp_path / f"day{i}.csv")
    options = [str(tmp_path / "day*.csv"), "--biases", "azimuth,range", "--leg-duration", "300", "--json"]
    sequential = _cli_json(capsys, ["estimate", *options])
    on_dask = _cli_json(capsys, ["estimate", *options, "--workers", "2"])
    for n, entry in sequential["biases"].items():
        for key, value in entry.items():
            assert on_dask["biases"][n][key] == pytest.approx(value, rel=1e-9, abs=1e-12)
    assert on_dask["files"] == sequential["files"]


def test_plot_files_at_fsspec_urls(archive, scene, tmp_path):
    """URLs (here fsspec's in-memory and file:// filesystems) are read as the local files are."""
    fsspec = pytest.importorskip("fsspec")
    _, _, pieces, _ = archive
    local = []
    for i, p in enumerate(pieces):
        p.to_csv(tmp_path / f"day{i}.csv")
        local.append(tmp_path / f"day{i}.csv")
        with fsspec.open(f"memory://archive/day{i}.csv", "wb") as f:
            f.write(local[-1].read_bytes())
    on_disk = azacc.estimate_biases(
        azacc.plot_files(local, scene.names), scene, biases=KINDS, leg_duration=300.0
    )
    urls = azacc.plot_files("memory://archive/day*.csv", scene.names)
    assert [str(f.path).split("://")[0] for f in urls] == ["memory"] * 3
    assert [str(f.path).rsplit("/", 1)[1] for f in urls] == [f"day{i}.csv" for i in range(3)]
    _assert_same(azacc.estimate_biases(urls, scene, biases=KINDS, leg_duration=300.0), on_disk)
    files = azacc.plot_files(f"file://{tmp_path}/day*.csv", scene.names)
    assert len(files) == 3 and len(files[0]()) == len(pieces[0])
    with pytest.raises(azacc.PlotFileError, match="matches no file"):
        azacc.plot_files("memory://archive/none*.csv", scene.names)
    with fsspec.open("memory://archive/bad.csv", "wb") as f:
        f.write(b"time_s,radar\n")
    with pytest.raises(azacc.PlotFileError, match=r"memory://.*archive/bad.csv: missing column"):
        azacc.plot_files("memory://archive/bad.csv", scene.names)[0]()


def test_a_file_named_twice_is_refused(archive, scene, tmp_path):
    archive[2][0].to_csv(tmp_path / "day0.csv")
    with pytest.raises(azacc.PlotFileError, match="named twice"):
        azacc.plot_files([tmp_path / "day0.csv", str(tmp_path / "day*.csv")], scene.names)
