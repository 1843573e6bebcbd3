"""The README's code runs as written."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_own_diagram_snippet_builds():
    text = README.read_text()
    section = text.split("## Using the systems in your own diagram", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    namespace: dict = {}
    exec(compile(code, "README snippet", "exec"), namespace)
    constraints, controller = namespace["constraints"], namespace["controller"]
    assert constraints.max_rows == controller.redundancy
    assert controller.activation_zone > 0.0


def test_the_scene_obstacles_snippet_builds_on_the_own_diagram():
    """The SceneGraph obstacles' snippet, after the own-diagram one: the arm is not its obstacle."""
    section = README.read_text().split("## Using the systems in your own diagram", 1)[1]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    (scene_code,) = [code for code in blocks if "SceneGraphObstacles" in code]
    namespace: dict = {}
    exec(compile(blocks[0], "README snippet", "exec"), namespace)
    exec(compile(scene_code, "README snippet", "exec"), namespace)
    inspector = namespace["scene_graph"].model_inspector()
    assert len(inspector.GetAllGeometryIds()) > 0  # the arm's, all left out
    assert namespace["named"] == [] and namespace["scene"].num_spheres == 0
