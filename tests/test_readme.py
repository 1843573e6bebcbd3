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
