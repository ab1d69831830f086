"""Stone Soup interop: the bearing and yaw conventions pinned against Stone Soup itself, biases
recovered from Stone Soup's own detections, and exact round trips."""

import datetime

import numpy as np
import pytest

pytest.importorskip("stonesoup")

from stonesoup.models.measurement.nonlinear import CartesianToBearingRange, CartesianToBearingRangeRate
from stonesoup.models.transition.linear import CombinedLinearGaussianTransitionModel, ConstantVelocity
from stonesoup.sensor.radar import RadarBearingRange
from stonesoup.types.array import StateVector
from stonesoup.types.detection import Detection
from stonesoup.types.groundtruth import GroundTruthPath, GroundTruthState

import azacc
from azacc.interop.stonesoup import (
    azimuth_to_bearing,
    bearing_to_azimuth,
    detections_from_plots,
    plots_from_detections,
    sensors_from_scene,
)

T0 = datetime.datetime(2024, 5, 1, 12, 0, 0)
SCENE = azacc.Scene(
    positions=np.array([[0.0, 0.0], [120.0, 10.0], [40.0, 150.0], [160.0, 170.0]]),  # km
    sigma_range=np.array([0.05, 0.08, 0.06, 0.07]),  # km
    sigma_azimuth=np.radians([0.05, 0.08, 0.06, 0.07]),
    n=np.full(4, 60.0),
    names=["A", "B", "C", "D"],
)
YAW = np.radians([0.30, -0.20, 0.50, 0.10])  # the sensors' true yaw offsets, rad


def _azimuth(target_km, site_km):
    d = np.asarray(target_km) - np.asarray(site_km)
    return np.arctan2(d[0], d[1]) % (2 * np.pi)  # docs/model.md §1: clockwise from north


def _radar(site_m, yaw, sigma_az=1e-9, sigma_r=1e-6, seed=None):
    """A Stone Soup radar, built with Stone Soup's API alone (metres, radians)."""
    return RadarBearingRange(
        ndim_state=4,
        position_mapping=(0, 2),
        noise_covar=np.diag([sigma_az**2, sigma_r**2]),
        position=StateVector([site_m[0], site_m[1], 0.0]),
        orientation=StateVector([0.0, 0.0, yaw]),
        seed=seed,
    )


def test_bearing_is_counter_clockwise_from_east_and_a_yaw_is_a_positive_azimuth_bias():
    """Pinned with Stone Soup's own sensor: a yaw ψ makes the measured bearing θ − ψ, so azacc's
    azimuth π/2 − bearing comes out ψ too large: the azimuth bias is Δ = +ψ."""
    site = np.array([10_000.0, -5_000.0])  # m
    psi = np.radians(2.0)
    sensor = _radar(site, psi)
    scene = SCENE.replace(positions=np.array([site / 1000, [500.0, 500.0], [600.0, 0.0], [0.0, 600.0]]))
    path = GroundTruthPath()
    for azimuth_deg in (0.0, 90.0, 30.0, 225.0):
        a = np.radians(azimuth_deg)
        target = site + 40_000.0 * np.array([np.sin(a), np.cos(a)])  # x east, y north
        state = GroundTruthState(StateVector([target[0], 0.0, target[1], 0.0]), timestamp=T0)
        path.append(state)
        (det,) = sensor.measure({path}, noise=False)
        bearing = float(det.state_vector[0, 0])
        # Stone Soup: counter-clockwise from the x axis (east), less the yaw
        assert np.cos(bearing) == pytest.approx(np.cos(np.pi / 2 - a - psi), abs=1e-12)
        assert np.sin(bearing) == pytest.approx(np.sin(np.pi / 2 - a - psi), abs=1e-12)
        assert float(det.state_vector[1, 0]) == pytest.approx(40_000.0, rel=1e-12)
        det.metadata["aircraft"] = "X"
        plots = plots_from_detections([det], scene)
        assert plots.radar[0] == 0 and plots.range[0] == pytest.approx(40.0, rel=1e-12)
        measured = plots.azimuth[0]
        assert np.angle(np.exp(1j * (measured - a))) == pytest.approx(+psi, abs=1e-12)  # Δ = +yaw
        known = plots_from_detections([det], scene, rotation="known").azimuth[0]
        assert np.angle(np.exp(1j * (known - a))) == pytest.approx(0.0, abs=1e-12)
    assert bearing_to_azimuth(0.0) == pytest.approx(np.pi / 2)  # east
    assert bearing_to_azimuth(np.pi / 2) == pytest.approx(0.0)  # north
    assert azimuth_to_bearing(np.pi) == pytest.approx(-np.pi / 2)  # south


def _stone_soup_detections(steps=61, dt=5.0, seed=4):
    """Six straight tracks (Stone Soup's constant-velocity model without noise), each seen by
    the four radars every `dt` s; the radars turned by `YAW`, with the scene's σ's."""
    rng = np.random.default_rng(seed)
    transition = CombinedLinearGaussianTransitionModel([ConstantVelocity(0.0), ConstantVelocity(0.0)])
    sensors = [
        _radar(
            1000 * SCENE.positions[k],
            YAW[k],
            float(SCENE.sigma_azimuth[k]),
            1000 * float(SCENE.sigma_range[k]),
            seed=10 + k,
        )
        for k in range(4)
    ]
    paths = []
    for _ in range(6):
        start = rng.uniform([10_000, 20_000], [150_000, 150_000])
        heading = rng.uniform(0, 2 * np.pi)
        v = 230.0 * np.array([np.cos(heading), np.sin(heading)])  # m/s
        paths.append(GroundTruthPath([GroundTruthState([start[0], v[0], start[1], v[1]], timestamp=T0)]))
    detections = set()
    for step in range(steps):
        if step:
            for path in paths:
                state = transition.function(
                    path[-1], noise=False, time_interval=datetime.timedelta(seconds=dt)
                )
                path.append(
                    GroundTruthState(state, timestamp=path[-1].timestamp + datetime.timedelta(seconds=dt))
                )
        for sensor in sensors:
            detections |= sensor.measure(set(paths), noise=True)
    return detections, paths


@pytest.fixture(scope="module")
def stone_soup():
    return _stone_soup_detections()


@pytest.mark.slow
def test_estimate_biases_recovers_stone_soup_yaw_offsets(stone_soup):
    detections, paths = stone_soup
    plots = plots_from_detections(detections, SCENE)
    assert len(plots) == 6 * 4 * 61 and set(plots.aircraft_ids) == {p.id for p in paths}
    assert plots.time.min() == 0 and plots.time.max() == 300
    est = azacc.estimate_biases(plots, SCENE)
    assert est.converged and not est.warnings
    z = (est.value("azimuth") - YAW) / est.std_of("azimuth")
    assert np.all(np.abs(z) < 4.5), z  # the pinned sign: Δ = +yaw
    assert np.all(est.std_of("azimuth") < 0.2 * np.abs(YAW))  # a real test: the yaws are resolved
    # Read as known orientations, the yaws are undone: no bias left.
    known = azacc.estimate_biases(plots_from_detections(detections, SCENE, rotation="known"), SCENE)
    assert np.all(np.abs(known.value("azimuth") / known.std_of("azimuth")) < 4.5)


def test_plots_detections_plots_round_trip_is_exact(stone_soup):
    plots = plots_from_detections(stone_soup[0], SCENE)
    epoch = datetime.datetime(2031, 1, 2, 3, 4, 5)
    for rotation in ("bias", "known"):
        dets = detections_from_plots(plots, SCENE, orientation=YAW, rotation=rotation, epoch=epoch)
        assert all(isinstance(d.measurement_model, CartesianToBearingRange) for d in dets)
        back = plots_from_detections(dets, SCENE, rotation=rotation, epoch=epoch)
        np.testing.assert_allclose(back.time, plots.time, rtol=0, atol=1e-6)  # datetime: 1 µs
        np.testing.assert_array_equal(back.radar, plots.radar)
        np.testing.assert_array_equal(back.aircraft, plots.aircraft)
        assert back.aircraft_ids == plots.aircraft_ids and back.names == plots.names
        np.testing.assert_allclose(back.range, plots.range, rtol=1e-15)
        np.testing.assert_allclose(np.angle(np.exp(1j * (back.azimuth - plots.azimuth))), 0, atol=1e-14)
        assert np.all((back.azimuth >= 0) & (back.azimuth < 2 * np.pi))
    # With known orientations, Stone Soup's own inverse puts each detection at azacc's mark.
    first = plots.select(slice(0, 50))
    dets = detections_from_plots(first, SCENE, orientation=YAW, rotation="known")
    marks = first.marks(SCENE.positions)
    for det, mark in zip(dets, marks):
        xy = det.measurement_model.inverse_function(det)
        np.testing.assert_allclose([float(xy[0, 0]), float(xy[2, 0])], 1000 * mark, rtol=0, atol=1e-6)
        assert det.metadata["radar"] in SCENE.names
        model = det.measurement_model
        k = SCENE.names.index(det.metadata["radar"])
        np.testing.assert_allclose(
            np.diag(model.noise_covar), [SCENE.sigma_azimuth[k] ** 2, (1000 * SCENE.sigma_range[k]) ** 2]
        )
        assert float(model.rotation_offset[2, 0]) == pytest.approx(YAW[k])


def test_sensors_from_scene_stand_at_the_sites_and_carry_the_yaw_as_bias():
    scenario = azacc.scenarios.builtin("west_siberia")
    scene = scenario.scene
    yaw = np.radians([0.1, -0.3, 0.2, 0.0, 0.4])
    sensors = sensors_from_scene(scene, orientation=yaw, seed=1)
    assert len(sensors) == scene.num_radars and all(isinstance(s, RadarBearingRange) for s in sensors)
    target = np.array([-100.0, -100.0])  # km: beyond the max_range of TOM (150 km) and KLP (400 km)
    state = GroundTruthState(StateVector([1000 * target[0], 0.0, 1000 * target[1], 0.0]), timestamp=T0)
    path = GroundTruthPath([state])
    detections = []
    for k, sensor in enumerate(sensors):
        np.testing.assert_allclose(
            np.asarray(sensor.position).ravel()[:2], 1000 * np.asarray(scene.positions[k])
        )
        assert float(sensor.orientation[2, 0]) == pytest.approx(yaw[k], abs=1e-12)
        assert sensor.max_range == pytest.approx(1000 * float(scene.max_range[k]))
        model = sensor.measurement_model
        np.testing.assert_allclose(
            np.diag(model.noise_covar), [scene.sigma_azimuth[k] ** 2, (1000 * scene.sigma_range[k]) ** 2]
        )
        far = np.hypot(*(target - np.asarray(scene.positions[k]))) > float(scene.max_range[k])
        found = sensor.measure({path}, noise=False)
        assert len(found) == (0 if far else 1)
        detections += list(found)
    plots = plots_from_detections(detections, scene)
    assert [scene.names[k] for k in sorted(plots.radar)] == ["NSK", "BRN", "KEM"]
    for i, k in enumerate(plots.radar):
        true = _azimuth(target, scene.positions[k])
        assert np.angle(np.exp(1j * (plots.azimuth[i] - true))) == pytest.approx(yaw[k], abs=1e-12)
        assert plots.range[i] == pytest.approx(
            np.hypot(*(target - np.asarray(scene.positions[k]))), rel=1e-12
        )


def test_bad_detections_are_clear_errors():
    model = CartesianToBearingRange(
        ndim_state=4, mapping=(0, 2), noise_covar=np.eye(2), translation_offset=StateVector([0.0, 0.0])
    )
    good = Detection(
        StateVector([0.1, 1000.0]), timestamp=T0, measurement_model=model, metadata={"aircraft": 1}
    )
    assert plots_from_detections([good], SCENE).radar[0] == 0
    with pytest.raises(ValueError, match="names no aircraft"):
        plots_from_detections([Detection(good.state_vector, timestamp=T0, measurement_model=model)], SCENE)
    rate = CartesianToBearingRangeRate(
        ndim_state=6, mapping=(0, 2, 4), velocity_mapping=(1, 3, 5), noise_covar=np.eye(3)
    )
    with pytest.raises(ValueError, match="azacc reads CartesianToBearingRange"):
        plots_from_detections(
            [Detection(StateVector([0.1, 1.0, 2.0]), timestamp=T0, measurement_model=rate)], SCENE
        )
    away = CartesianToBearingRange(
        ndim_state=4, mapping=(0, 2), noise_covar=np.eye(2), translation_offset=StateVector([5000.0, 0.0])
    )
    with pytest.raises(ValueError, match="5 km from the nearest radar of the scene, 'A'"):
        plots_from_detections(
            [Detection(good.state_vector, timestamp=T0, measurement_model=away, metadata={"aircraft": 1})],
            SCENE,
        )
    # ... unless the metadata names the radar, or the unit is km (the offset is then 5000 km).
    named = Detection(
        good.state_vector, timestamp=T0, measurement_model=away, metadata={"aircraft": 1, "radar": "B"}
    )
    assert plots_from_detections([named], SCENE).radar[0] == 1
    rolled = CartesianToBearingRange(
        ndim_state=4, mapping=(0, 2), noise_covar=np.eye(2), rotation_offset=StateVector([0.1, 0.0, 0.0])
    )
    with pytest.raises(ValueError, match="only a yaw is allowed"):
        plots_from_detections(
            [Detection(good.state_vector, timestamp=T0, measurement_model=rolled, metadata={"aircraft": 1})],
            SCENE,
        )
    with pytest.raises(ValueError, match="unknown length unit 'ft'"):
        plots_from_detections([good], SCENE, length_unit="ft")
    with pytest.raises(ValueError, match="rotation must be one of"):
        plots_from_detections([good], SCENE, rotation="true")
