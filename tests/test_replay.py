"""The Meshcat overlay and the offline HTML replay (no browser; see test_replay_browser)."""

from __future__ import annotations

import base64
import re
import struct

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from oac_drake.core.evaluation import ActiveConstraints
from oac_drake.core.obstacles import ObstacleSet
from oac_drake.diagrams.scenario_diagram import build_scenario_diagram
from oac_drake.replay import external_urls, make_meshcat, write_replay
from oac_drake.scenarios.scenario import load_scenario
from oac_drake.systems.meshcat_overlay import PREFIX, ConstraintOverlay

MAX_REPLAY_BYTES = 10 * 1024 * 1024
SLOT0 = f"{PREFIX}/constraints/0"


class FakeMeshcat:
    """Records the calls the overlay makes, in order."""

    def __init__(self):
        self.calls = []

    def __getattr__(self, name):
        def record(*args):
            self.calls.append((name, *args))

        return record

    def last(self, name, path, prop=None):
        for call in reversed(self.calls):
            if call[0] == name and call[1] == path and (prop is None or call[2] == prop):
                return call
        return None


def _active(points, ids):
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    return ActiveConstraints.none(7)._replace(
        points=points,
        obstacle_ids=np.asarray(ids, dtype=int),
        normals=np.zeros_like(points),
        g=np.full(len(points), -0.01),
        count=len(points),
    )


def _overlay(meshcat, **kwargs):
    overlay = ConstraintOverlay(
        meshcat, lambda t: np.array([t, 0.0, 0.5, 0, 0, 0, 0, 0, 0]), 1.0, **kwargs
    )
    context = overlay.CreateDefaultContext()
    obstacles = ObstacleSet(
        np.array([[0.3, 0.2, 0.75], [0.0, -0.4, 0.5]]), soi_radii=0.17, ids=np.array([4, 9])
    )
    overlay.get_obstacles_input_port().FixValue(context, obstacles)
    overlay.get_ee_reference_input_port().FixValue(context, np.arange(9.0))
    return overlay, context


def test_overlay_places_a_marker_and_segment_per_active_constraint():
    meshcat = FakeMeshcat()
    overlay, context = _overlay(meshcat, max_markers=4)
    point = np.array([0.25, 0.15, 0.7])
    overlay.get_active_constraints_input_port().FixValue(context, _active([point], [4]))
    context.SetTime(1.25)
    meshcat.calls.clear()
    overlay.ForcedPublish(context)

    slot0 = overlay.slot_paths[0]
    _, _, pose, t = meshcat.last("SetTransform", slot0)
    assert t == 1.25  # passed as time_in_recording
    np.testing.assert_allclose(pose.translation(), point)
    to_center = np.array([0.3, 0.2, 0.75]) - point
    np.testing.assert_allclose(
        pose.rotation().matrix()[:, 2], to_center / np.linalg.norm(to_center), atol=1e-12
    )
    _, _, _, scale, t = meshcat.last("SetProperty", f"{slot0}/segment", "scale")
    np.testing.assert_allclose(scale, [1.0, 1.0, np.linalg.norm(to_center)])
    assert meshcat.last("SetProperty", slot0, "visible")[3:] == (True, 1.25)
    for slot in overlay.slot_paths[1:]:
        assert meshcat.last("SetProperty", slot, "visible")[3:] == (False, 1.25)
    _, _, pose, _ = meshcat.last("SetTransform", f"{PREFIX}/reference")
    np.testing.assert_allclose(pose.translation(), [0.0, 1.0, 2.0])

    # Constraint gone: the slot is hidden, and only then is visibility re-sent.
    # The periodic publish sends visibility only when it changes.
    simulator = Simulator(overlay, context)
    simulator.AdvanceTo(1.3)
    overlay.get_active_constraints_input_port().FixValue(context, _active([], []))
    meshcat.calls.clear()
    simulator.AdvanceTo(1.4)
    visibility = [c for c in meshcat.calls if c[0] == "SetProperty" and c[2] == "visible"]
    assert visibility == [("SetProperty", slot0, "visible", False, 1.3125)]
    assert len([c for c in meshcat.calls if c[0] == "SetTransform"]) == 3  # 42..44 / 32 s


def test_overlay_pool_is_fixed_and_unknown_obstacles_are_skipped():
    meshcat = FakeMeshcat()
    overlay, context = _overlay(meshcat, max_markers=2)
    created = [c[1] for c in meshcat.calls if c[0] == "SetObject"]
    points = [[0.1, 0.0, 0.5], [0.2, 0.0, 0.5], [0.3, 0.0, 0.5], [0.4, 0.0, 0.5]]
    overlay.get_active_constraints_input_port().FixValue(context, _active(points, [9, 77, 4, 4]))
    meshcat.calls.clear()
    overlay.ForcedPublish(context)
    assert not [c for c in meshcat.calls if c[0] in ("SetObject", "SetLine", "Delete")]
    # Row 1 has no obstacle 77 in the set: slots take rows 0 and 2.
    np.testing.assert_allclose(
        meshcat.last("SetTransform", overlay.slot_paths[1])[2].translation(), points[2]
    )
    assert all(meshcat.last("SetProperty", s, "visible")[3] for s in overlay.slot_paths)
    assert len(overlay.slot_paths) == 2
    assert len(created) == 2 * 2 + 1  # point and rod per slot, the reference marker


def test_overlay_draws_the_reference_path():
    meshcat = FakeMeshcat()
    overlay, _ = _overlay(meshcat, path_samples=11)
    lines = [c for c in meshcat.calls if c[0] == "SetLine"]
    assert len(lines) == 1 and lines[0][1] == f"{PREFIX}/reference_path"
    np.testing.assert_allclose(lines[0][2][0], np.linspace(0.0, 1.0, 11))
    np.testing.assert_allclose(overlay.path_vertices[2], 0.5)


def test_overlay_unconnected_constraints_draw_nothing():
    meshcat = FakeMeshcat()
    overlay = ConstraintOverlay(meshcat)
    context = overlay.CreateDefaultContext()
    overlay.ForcedPublish(context)
    assert all(not meshcat.last("SetProperty", s, "visible")[3] for s in overlay.slot_paths)


def test_overlay_in_real_meshcat_and_recording():
    meshcat = make_meshcat()
    overlay, context = _overlay(meshcat)
    assert meshcat.HasPath(SLOT0) and meshcat.HasPath(f"{PREFIX}/reference_path")
    meshcat.StartRecording(frames_per_second=32)
    overlay.get_active_constraints_input_port().FixValue(context, _active([], []))
    overlay.ForcedPublish(context)
    overlay.get_active_constraints_input_port().FixValue(context, _active([[0.25, 0.15, 0.7]], [4]))
    context.SetTime(0.5)
    overlay.ForcedPublish(context)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    tracks = _animation_tracks(meshcat.StaticHtml())
    assert tracks[SLOT0][".visible"] == [(0, False), (16, True)]
    assert tracks[f"{SLOT0}/segment"][".scale"][0][0] == 16
    assert tracks[f"{PREFIX}/constraints/1"][".visible"] == [(0, False), (16, False)]


def test_external_url_check_finds_loaded_urls_only():
    html = (
        '<script src="https://cdn.example.com/three.js"></script>'
        "<link href='http://example.org/a.css'>"
        '/* see https://github.com/meshcat-dev/meshcat */ fetch("data:x;base64,AA==")'
        'import("https://example.net/m.js"); fetch( "https://example.io/d")'
    )
    assert external_urls(html) == [
        "https://cdn.example.com/three.js",
        "http://example.org/a.css",
        "https://example.net/m.js",
        "https://example.io/d",
    ]


@pytest.fixture(scope="module")
def elbow_replay(tmp_path_factory):
    """A full replay of elbow_sphere (4 s) with the adaptive controller."""
    path = tmp_path_factory.mktemp("replay") / "elbow_sphere_adaptive.html"
    assert write_replay(load_scenario("elbow_sphere"), "adaptive", path) == path
    return path


def test_replay_is_small_and_self_contained(elbow_replay):
    size = elbow_replay.stat().st_size
    assert 0 < size < MAX_REPLAY_BYTES
    html = elbow_replay.read_text(encoding="utf-8")
    assert external_urls(html) == []
    assert not re.search(r"<script[^>]+\bsrc\s*=", html, re.IGNORECASE)
    assert not re.search(r"<link\b", html, re.IGNORECASE)
    # The page's own script (after the inlined library) opens no websocket.
    page = html[html.index("</script>") :]
    assert "new WebSocket" not in page and ".connect(" not in page
    # The page carries its scene as data: URLs only.
    assert set(re.findall(r"\bfetch\(\s*[\"']([a-z]+):", html)) == {"data"}


def test_replay_records_arm_and_overlay(elbow_replay):
    tracks = _animation_tracks(elbow_replay.read_text(encoding="utf-8"))
    assert any("oac_arm7/link4" in path for path in tracks)
    visible = tracks[SLOT0][".visible"]
    # The elbow is within the constraint system's influence distance (the
    # widest zone, 9 cm) of the sphere all run: its slot is shown throughout,
    # and its critical point moves along the link as the arm goes past.
    assert visible[0] == (0, True) and all(value for _, value in visible)
    positions = {tuple(np.round(value, 4)) for _, value in tracks[SLOT0][".position"]}
    assert len(positions) > 20
    assert len(tracks[f"{PREFIX}/reference"][".position"]) > 100


def test_build_adds_overlay_only_with_meshcat():
    scenario = load_scenario("elbow_sphere")
    plain = build_scenario_diagram(scenario, "adaptive")
    assert not plain.diagram.HasSubsystemNamed("constraint_overlay")
    drawn = build_scenario_diagram(scenario, "adaptive", meshcat=make_meshcat())
    assert drawn.diagram.HasSubsystemNamed("constraint_overlay")


# --- reading the recording back out of the HTML ------------------------------


def _animation_tracks(html: str) -> dict:
    """{path: {track name: [(frame, value), ...]}} of the page's set_animation."""
    for payload in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html):
        message = _unpack(base64.b64decode(payload))
        if message.get("type") == "set_animation":
            return {
                a["path"]: {
                    t["name"]: [(k["time"], k["value"]) for k in t["keys"]]
                    for t in a["clip"]["tracks"]
                }
                for a in message["animations"]
            }
    raise AssertionError("the page has no animation")


def _unpack(data: bytes):
    """Decodes one msgpack value (the subset meshcat messages use)."""
    value, end = _decode(data, 0)
    assert end == len(data)
    return value


def _decode(b: bytes, i: int):
    c = b[i]
    i += 1
    if c <= 0x7F:
        return c, i
    if c >= 0xE0:
        return c - 0x100, i
    if 0x80 <= c <= 0x8F:
        return _map(b, i, c & 0x0F)
    if 0x90 <= c <= 0x9F:
        return _array(b, i, c & 0x0F)
    if 0xA0 <= c <= 0xBF:
        n = c & 0x1F
        return b[i : i + n].decode(), i + n
    simple = {0xC0: None, 0xC2: False, 0xC3: True}
    if c in simple:
        return simple[c], i
    sized = {0xCC: "B", 0xCD: ">H", 0xCE: ">I", 0xCF: ">Q", 0xD0: "b", 0xD1: ">h", 0xD2: ">i"}
    sized.update({0xD3: ">q", 0xCA: ">f", 0xCB: ">d"})
    if c in sized:
        fmt = sized[c]
        return struct.unpack_from(fmt, b, i)[0], i + struct.calcsize(fmt)
    lengths = {0xD9: "B", 0xDA: ">H", 0xDB: ">I", 0xC4: "B", 0xC5: ">H", 0xC6: ">I"}
    lengths.update({0xDC: ">H", 0xDD: ">I", 0xDE: ">H", 0xDF: ">I", 0xC7: "B", 0xC8: ">H"})
    lengths[0xC9] = ">I"
    if c in lengths:
        fmt = lengths[c]
        n = struct.unpack_from(fmt, b, i)[0]
        i += struct.calcsize(fmt)
        if c in (0xD9, 0xDA, 0xDB):
            return b[i : i + n].decode(), i + n
        if c in (0xDC, 0xDD):
            return _array(b, i, n)
        if c in (0xDE, 0xDF):
            return _map(b, i, n)
        if c in (0xC7, 0xC8, 0xC9):  # ext: type byte, then n bytes
            return b[i + 1 : i + 1 + n], i + 1 + n
        return b[i : i + n], i + n
    fixext = {0xD4: 1, 0xD5: 2, 0xD6: 4, 0xD7: 8, 0xD8: 16}
    if c in fixext:
        n = fixext[c]
        return b[i + 1 : i + 1 + n], i + 1 + n
    raise ValueError(f"msgpack byte 0x{c:02x} at {i - 1} not handled")


def _array(b, i, n):
    out = []
    for _ in range(n):
        v, i = _decode(b, i)
        out.append(v)
    return out, i


def _map(b, i, n):
    out = {}
    for _ in range(n):
        k, i = _decode(b, i)
        v, i = _decode(b, i)
        out[k] = v
    return out, i
