"""Built-in scenarios, each a TOML file shipped inside the package."""

import tomllib
from importlib.resources import as_file, files
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .._engine.scene import Scene
    from .._scenario import Scenario

__all__ = ["builtin", "listing", "names", "novosibirsk"]


def names() -> list[str]:
    """The names of the built-in scenarios."""
    return sorted(p.name.removesuffix(".toml") for p in files(__name__).iterdir() if p.name.endswith(".toml"))


def listing() -> list[tuple[str, tuple[str, ...], str]]:
    """(name, radar names, description) of every built-in scenario, read from the files alone
    (no scene is built, so that listing them needs no JAX)."""
    rows = []
    for name in names():
        data = tomllib.loads((files(__name__) / f"{name}.toml").read_text(encoding="utf-8"))
        radars = tuple(str(r["name"]) for r in data["radar"])
        rows.append((name, radars, str(data.get("description", ""))))
    return rows


def builtin(name: str) -> "Scenario":
    """The built-in scenario `name` (see `names()`), with its title and description."""
    from .._scenario import read_scenario

    if name not in names():
        raise ValueError(f"unknown built-in scenario {name!r}; available: {', '.join(names())}")
    with as_file(files(__name__) / f"{name}.toml") as path:
        return read_scenario(path)


def novosibirsk() -> "Scene":
    """The four radars of the paper's Novosibirsk zone (Fig. 2).

    Positions are the paper's: A (0, 0), B (1, −2), C (225, 33), D (25, 380) km. The paper gives
    neither the radars' accuracies nor their counts; these values are **assumptions**, chosen
    within Eurocontrol's 1997 radar surveillance standard (docs/model.md, section 9):

    | radar | role (assumed)         | σ_range | σ_azimuth | n  |
    |-------|------------------------|---------|-----------|----|
    | A     | monopulse SSR, terminal| 45 m    | 0.05°     | 60 |
    | B     | primary radar, terminal| 120 m   | 0.15°     | 60 |
    | C     | en-route SSR           | 70 m    | 0.08°     | 30 |
    | D     | en-route SSR           | 70 m    | 0.08°     | 30 |

    n counts a 5-minute observation window: 5 s scans for the terminal radars, 10 s en route.
    """
    return builtin("novosibirsk").scene
