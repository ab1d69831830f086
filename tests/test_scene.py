"""Scene construction: what is accepted, and the errors for what is not."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import azacc

GOOD = dict(
    positions=[[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]],
    sigma_range=[0.1] * 3,
    sigma_azimuth=[1e-3] * 3,
    n=[10.0] * 3,
)


def _scene(**changes):
    return azacc.Scene(**{**GOOD, **changes})


def test_defaults_and_fields():
    scene = _scene()
    assert scene.names == ("R1", "R2", "R3") and scene.num_radars == 3
    assert scene.index("R2") == 1 and scene.index(-1) == 2
    assert jax.tree.leaves(scene)[0].shape == (3, 2)  # names are static, not leaves


@pytest.mark.parametrize(
    "changes, match",
    [
        (
            dict(positions=np.zeros((0, 2)), sigma_range=[], sigma_azimuth=[], n=[]),
            "at least one radar",
        ),
        (dict(positions=[0.0, 1.0, 2.0]), r"positions must have shape \(M, 2\)"),
        (dict(sigma_range=[0.1, 0.1]), r"sigma_range must have shape \(3,\)"),
        (dict(n=[[10.0] * 3]), r"n must have shape \(3,\)"),
        (dict(sigma_range=[0.1, -0.1, 0.1]), r"sigma_range of radar 'R2' \(index 1\) must be finite and > 0"),
        (
            dict(sigma_azimuth=[1e-3, 1e-3, 0.0]),
            r"sigma_azimuth of radar 'R3' \(index 2\) must be finite and > 0",
        ),
        (dict(n=[10.0, 0.0, 10.0]), r"n of radar 'R2' \(index 1\) must be finite and > 0"),
        (
            dict(positions=[[0.0, np.nan], [10.0, 0.0], [0.0, 10.0]]),
            r"positions of radar 'R1' \(index 0\) must be finite",
        ),
        (dict(n=[10.0, np.inf, 10.0]), r"n of radar 'R2'"),
        (dict(names=["a", "b"]), "names must hold 3 names"),
        (dict(names=["a", "b", "a"]), r"radar name 'a' is used twice \(radars 0 and 2\)"),
        (dict(names=["a", "", "c"]), "radar 1 has an empty name"),
    ],
)
def test_bad_scenes_raise_value_error_naming_field_and_radar(changes, match):
    with pytest.raises(ValueError, match=match):
        _scene(**changes)


def test_unknown_radar_and_replace_field():
    scene = _scene(names=["A", "B", "C"])
    with pytest.raises(ValueError, match=r"unknown radar 'Z'; the scene has 'A', 'B', 'C'"):
        scene.index("Z")
    with pytest.raises(ValueError, match="radar index 5 out of range"):
        scene.index(5)
    with pytest.raises(ValueError, match="unknown field 'sigma'"):
        scene.replace(sigma=1.0)
    assert scene.replace(n=[5.0, 5.0, 5.0]).names == ("A", "B", "C")


def test_bad_points_and_schedules_raise():
    scene = _scene()
    with pytest.raises(ValueError, match=r"points must have shape \(..., 2\)"):
        azacc.J(scene, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="equal length"):
        azacc.bias_covariance_schedule(scene, np.zeros(2) + 5, np.arange(4.0), np.arange(3))
    with pytest.raises(ValueError, match=r"radar\[3\] = 3 is not a radar index; allowed 0..2"):
        azacc.bias_covariance_schedule(scene, np.zeros(2) + 5, np.arange(4.0), np.array([0, 1, 2, 3]))
    with pytest.raises(ValueError, match="integer radar indices"):
        azacc.bias_covariance_schedule(scene, np.zeros(2) + 5, np.arange(3.0), np.arange(3.0))


def test_scene_can_be_built_inside_jit():
    # Values cannot be checked on tracers; construction still works and shapes are still checked.
    @jax.jit
    def f(positions):
        return azacc.J(_scene(positions=positions), jnp.array([5.0, 5.0]))

    assert np.isfinite(f(jnp.asarray(GOOD["positions"])))
