"""The README's set-up commands are what CI runs, and what the README points at exists."""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _setup_commands() -> list[str]:
    """The one-line commands of the README's fenced ``bash`` blocks under 'Set-up'."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Set-up", 1)[1].split("\n## ", 1)[0]
    return [block.strip() for block in re.findall(r"```bash\n(.*?)```", section, flags=re.S)]


def test_ci_runs_the_readmes_two_setup_commands_verbatim_in_a_venv() -> None:
    commands = _setup_commands()
    assert len(commands) == 2 and all("\n" not in c for c in commands), commands
    assert "sil_sumo run" in commands[0] and "pytest" in commands[1]
    ci_lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()]
    for command in commands:
        assert command in ci_lines, f".ci/run does not run the README command {command!r}"
    # ... inside a fresh venv, created before the first command.
    venv_at = next(i for i, line in enumerate(ci_lines) if "-m venv" in line and not line.startswith("#"))
    assert venv_at < ci_lines.index(commands[0])
    assert any(line.startswith(". ") and "bin/activate" in line for line in ci_lines[venv_at:ci_lines.index(commands[0])])


def test_every_relative_link_of_the_readme_exists() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    relative = [link for link in links if "://" not in link]
    assert relative, "the README links no docs"
    missing = [link for link in relative if not (ROOT / link).exists()]
    assert not missing, missing


def test_every_command_the_readme_names_exists() -> None:
    """Each ``python -m sil_sumo CMD ...`` in the README is a command of the CLI (its --help runs)."""
    import subprocess
    import sys

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    names = sorted(set(re.findall(r"python -m sil_sumo ([a-z][a-z-]*)", text)))
    assert "run" in names and len(names) >= 8, names
    for name in names:
        done = subprocess.run([sys.executable, "-m", "sil_sumo", name, "--help"], cwd=ROOT,
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, f"python -m sil_sumo {name} --help: {done.stderr[-500:]}"


def test_the_readme_is_a_landing_page() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    assert "## Documentation" in text
