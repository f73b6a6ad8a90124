"""The README's Python blocks run as written, so they cannot drift from the code."""

from __future__ import annotations

import os
import re

from conftest import ROOT


def _python_blocks() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("\n## Python\n") :]
    section = section[: section.index("\n## ", 1)]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_the_readme_has_python_blocks():
    assert len(_python_blocks()) >= 3


def test_the_python_blocks_run(tmp_path, capsys):
    (tmp_path / "configs").symlink_to(ROOT / "configs")
    (tmp_path / "urdf").symlink_to(ROOT / "urdf")
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        scope: dict[str, object] = {}
        for block in _python_blocks():
            exec(compile(block, "README.md", "exec"), scope)  # running them is the point
    finally:
        os.chdir(cwd)
    out = capsys.readouterr().out.splitlines()
    assert re.fullmatch(r"\(\d+, 5\) True", out[1])  # the plan read back, on the path
    assert out[2] == "2 True True"
    assert out[3].endswith("True") and "cost.png" in out[3]
