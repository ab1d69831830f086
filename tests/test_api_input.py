"""Invalid arguments to the library are a ValueError naming the argument (hardening, round 2)."""

import numpy as np
import pytest

import azacc

SCENE = azacc.scenarios.novosibirsk()
POINT = np.array([[80.0, 60.0]])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"transition": -5.0}, "transition must be a finite edge width ≥ 0 km"),
        ({"transition": np.inf}, "transition must be a finite edge width"),
        ({"altitude": -1.0}, "altitude must be a finite number of km ≥ 0"),
        ({"altitude": np.nan}, "altitude must be a finite number of km ≥ 0"),
        ({"altitude": np.full(4, 9.0)}, "altitude must be one number of km for every radar"),
    ],
)
def test_coverage_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        azacc.J(SCENE, POINT, **kwargs)


def test_velocity_and_weights():
    kinds = ("azimuth", "time")
    ref = azacc.Reference(0.03, 60)
    with pytest.raises(ValueError, match="velocity must be finite"):
        azacc.bias_covariance(SCENE, POINT, kinds, velocity=[np.nan, 0.2], reference=ref)
    with pytest.raises(ValueError, match=r"velocity must have shape \(\.\.\., 2\)"):
        azacc.bias_covariance(SCENE, POINT, kinds, velocity=[0.1, 0.2, 0.3], reference=ref)
    zones = np.array([[80.0, 60.0], [150.0, 200.0], [0.0, 300.0]])
    with pytest.raises(ValueError, match="weights must be finite counts ≥ 0"):
        azacc.pooled_covariance(SCENE, zones, weights=[-1.0, 1.0, 1.0])
    assert np.isfinite(azacc.pooled_covariance(SCENE, zones, weights=[0.0, 1.0, 2.0])).all()
