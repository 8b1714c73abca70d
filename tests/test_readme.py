"""The README's Python tour runs as written (so the README cannot lie)."""

from __future__ import annotations

import re

from .conftest import REPO


def test_readme_python_snippets_run(tmp_path, monkeypatch):
    text = (REPO / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "the README has a Python tour"
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for code in blocks:  # one namespace, as a reader typing the blocks in order would have
        exec(compile(code, "README.md", "exec"), namespace)
    assert (tmp_path / "sphere.ply").exists()


def test_readme_quick_start_is_the_two_commands():
    text = (REPO / "README.md").read_text()
    quick = text.split("## Quick start", 1)[1].split("##", 1)[0]
    cmds = re.findall(r"^make (\w+)", quick, flags=re.M)
    assert cmds == ["demo", "test"]
