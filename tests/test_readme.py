"""The README's quickstart runs as written, and prints what the README shows."""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _section(title: str) -> str:
    text = (ROOT / "README.md").read_text()
    start = text.index(f"\n## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start : end if end > 0 else None]


def _blocks(section: str) -> list[tuple[str, str]]:
    return re.findall(r"```(\w*)\n(.*?)```", section, flags=re.S)


def test_the_quickstart_runs_and_prints_what_the_readme_shows(tmp_path: Path) -> None:
    shutil.copytree(ROOT / "problems", tmp_path / "problems")
    blocks = _blocks(_section("Quickstart"))
    commands = [line for lang, body in blocks if lang == "sh" for line in body.splitlines() if line.strip()]
    assert commands and all(c.startswith("delaysyn ") for c in commands)
    env = {**os.environ, "COLUMNS": "200"}
    for command in commands:
        args = [sys.executable, "-m", "delaysyn.cli", *shlex.split(command)[1:]]
        out = subprocess.run(args, cwd=tmp_path, capture_output=True, text=True, env=env, timeout=600)
        assert out.returncode == 0, (command, out.stderr)
        assert "Traceback" not in out.stderr
    result = json.loads((tmp_path / "result.json").read_text())
    shown = next(body for lang, body in blocks if lang == "")
    fields = dict(line.split(None, 1) for line in shown.splitlines() if line and not line.startswith("..."))
    assert fields["status"].startswith(result["status"])
    assert fields["gamma"] == f"{result['gamma']:.6g}"
    assert f"{result['conservatism']['gamma_lower']:.6g}" in fields["conservatism"]


def test_the_python_section_runs_as_written() -> None:
    import os

    text = (ROOT / "README.md").read_text()
    block = text[text.index("## From Python") :].split("```python")[1].split("```")[0]
    here = os.getcwd()
    os.chdir(ROOT)
    try:
        namespace: dict = {}
        exec(compile(block, "README.md (From Python)", "exec"), namespace)  # noqa: S102
    finally:
        os.chdir(here)
    assert namespace["res"].certified and namespace["rep"].stable_on_grid
    assert [str(r.status) for r in namespace["rows"]] == ["certified", "certified"]
