"""Self-contained HTML replays of a run: Meshcat's recording, saved to one file.

A replay is ``Meshcat.StaticHtml()`` after the run was recorded: the page
inlines three.js and meshcat.js and carries the scene and the animation as
``data:`` URLs, so it opens from disk, offline, with no server. The slider
under "Animations" in the control panel plays, pauses and scrubs it.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

if TYPE_CHECKING:
    from pydrake.geometry import Meshcat

    from oac_drake.scenarios.scenario import Scenario
    from oac_drake.simulation import RunResult

#: Patterns that would make a browser fetch an absolute http(s) URL when the
#: page loads: an element's src/href, a CSS url(), a module import, fetch().
#: (License comments and strings the page never loads are not matched.)
_EXTERNAL = re.compile(
    r"""(?:\bsrc\s*=\s*|\bhref\s*=\s*|\burl\(\s*|\bimport\s*\(?\s*|\bfrom\s+|\bfetch\(\s*)"""
    r"""["']?(https?://[^"'\s)>]+)""",
    re.IGNORECASE,
)

#: Links meshcat.js builds only when the user enters WebXR; never loaded otherwise.
_ALLOWED = ("https://immersiveweb.dev/",)


#: Default camera (position, target) in the world [m]: in front of the arm,
#: to its right, slightly above the shoulder, framing the built-in scenarios.
CAMERA = ((1.2, -0.35, 1.05), (0.25, 0.12, 0.5))


def set_default_view(meshcat: Meshcat) -> None:
    """Points ``meshcat``'s camera at the arm's workspace (:data:`CAMERA`)."""
    import numpy as np

    position, target = CAMERA
    meshcat.SetCameraPose(np.array(position), np.array(target))  # type: ignore[arg-type]  # pydrake stub


def make_meshcat() -> Meshcat:
    """A Meshcat for recording: localhost only, on a port the OS picks, default view."""
    from pydrake.geometry import Meshcat, MeshcatParams

    params = MeshcatParams()
    params.host = "localhost"
    params.port = 0
    params.show_stats_plot = False
    meshcat = Meshcat(params)
    set_default_view(meshcat)
    return meshcat


def save_replay(meshcat: Meshcat, path: str | Path) -> Path:
    """Writes ``meshcat``'s scene and published recording to ``path`` as HTML."""
    return write_html(meshcat.StaticHtml(), path)


def write_html(html: str, path: str | Path) -> Path:
    """Writes a replay page (folders are created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(html, encoding="utf-8")
    return path


def record_run(
    scenario: Scenario | str | Path,
    controller: str,
    duration: float | None = None,
    **options: Any,
) -> tuple[RunResult, str]:
    """Runs ``scenario`` recorded in a fresh Meshcat.

    Args:
        scenario: a Scenario, or a built-in name or YAML file.
        controller: a controller name.
        duration: simulate this long instead of the scenario's duration.
        options: passed to :func:`~oac_drake.simulation.run_scenario`.

    Returns:
        (the RunResult, the replay page as a string).
    """
    from oac_drake.scenarios.scenario import load_scenario
    from oac_drake.simulation import run_scenario

    if isinstance(scenario, (str, Path)):
        scenario = load_scenario(str(scenario))
    meshcat = make_meshcat()
    result = run_scenario(scenario, controller, meshcat=meshcat, duration=duration, **options)
    return result, meshcat.StaticHtml()


def write_replay(
    scenario: Scenario | str | Path,
    controller: str,
    path: str | Path,
    duration: float | None = None,
) -> Path:
    """Runs ``scenario`` under ``controller`` and writes an offline HTML replay.

    The replay shows the arm, the obstacles with their spheres of influence,
    the reference path, and the active constraints (critical points and their
    segments to the obstacle centres) over time.

    Args:
        scenario: a Scenario, or a built-in name or YAML file.
        controller: a controller name.
        path: the HTML file to write (folders are created).
        duration: simulate this long instead of the scenario's duration.

    Returns:
        ``path``, as a Path.

    Raises:
        InvalidInputError: ``path`` is a folder, or its folder cannot be made
            (checked before the run).
    """
    from oac_drake.analysis.run_checks import check_output_file

    path = cast(Path, check_output_file(path, "replay path"))
    return write_html(record_run(scenario, controller, duration)[1], path)


def external_urls(html: str) -> list[str]:
    """The absolute http(s) URLs that ``html`` would load (empty for a replay)."""
    return [url for url in _EXTERNAL.findall(html) if url not in _ALLOWED]
