"""A newcomer's path: a fresh virtual environment, ``pip install -e <repo>``, then every shell
command and Python example of README.md, run from a directory outside the repository.

The fenced ```bash and ```python blocks are extracted from whatever README.md holds. Within
bash blocks, setup and development lines are left out (``SKIPPED``: installing, cloning,
changing directory, running the test suite, developer scripts under ``experiments/``, git),
and the long commands run a quick variant of themselves (``quick_variant``: ``reproduce
--quick``, a 2 s ``simulate``, 8 Monte Carlo realisations, one tuning step), so that what is
checked is that every command and example works from anywhere, not the paper's timings. A
path argument that names a file of the repository (a study under ``experiments/studies/``)
is given as that file's absolute path, as a user pointing at their own file would; the
package's own scenarios must come by name.

It builds an environment (about a minute with pip's cache warm), so it runs only when
``JAXAUV_NEWCOMER_TEST=1``, once per CI run, and is marked ``slow``.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"

needs_env = pytest.mark.skipif(
    os.environ.get("JAXAUV_NEWCOMER_TEST") != "1",
    reason="builds a fresh virtual environment; set JAXAUV_NEWCOMER_TEST=1 (CI, once)",
)

# Setup and development lines: the environment is built by the test itself, and the rest
# needs a checkout by nature (the test suite, developer scripts, git).
SKIPPED = re.compile(
    r"^\s*(pip |python -m pip |python3? -m venv |git |cd |source |\. |pytest|python -m pytest"
    r"|python3? experiments/|PYTHONPATH=|for |done)"
)
BLOCK = re.compile(r"^```(bash|python)[^\n]*\n(.*?)^```", re.S | re.M)


def readme_blocks(text: str) -> list[tuple[str, str]]:
    """``(language, code)`` of every fenced bash and python block, in order."""
    return [(m.group(1), m.group(2)) for m in BLOCK.finditer(text)]


def commands(block: str) -> list[str]:
    """The runnable commands of a bash block: lines joined at a trailing backslash, split at
    ``&&``, setup and development commands left out."""
    joined = re.sub(r"\\\n\s*", " ", block)
    out = []
    for line in joined.splitlines():
        for part in line.split("&&"):
            part = part.strip()
            if part and not part.startswith("#") and not SKIPPED.match(part):
                out.append(part)
    return out


def _set_option(words: list[str], option: str, value: str | None) -> list[str]:
    """``words`` with ``option`` (and its value) replaced, or appended."""
    if option in words:
        i = words.index(option)
        del words[i : i + (1 if value is None else 2)]
    return [*words, option] + ([] if value is None else [value])


def quick_variant(command: str) -> str:
    """A short run of a long ``jaxauv`` command; anything else unchanged."""
    try:
        words = shlex.split(command, comments=True)
    except ValueError:
        return command
    if len(words) < 2 or words[0] != "jaxauv":
        return command
    sub = words[1]
    if sub == "reproduce":
        words = _set_option(words, "--quick", None)
    elif sub == "simulate":
        words = _set_option(words, "--duration", "2")
    elif sub == "montecarlo":
        words = _set_option(_set_option(words, "--n", "8"), "--duration", "2")
    elif sub == "tune":
        for option, value in (("--steps", "1"), ("--batch", "2"), ("--validation-size", "2"),
                              ("--train-duration", "1"), ("--validation-duration", "1"),
                              ("--no-plots", None)):
            words = _set_option(words, option, value)
    return shlex.join(words)


def repository_paths(command: str) -> str:
    """Each word that names a file of the repository (relative), as its absolute path."""
    def absolute(match: re.Match) -> str:
        word = match.group(0)
        return str(REPO / word) if (REPO / word).is_file() else word

    return re.sub(r"(?<![\w/.])[\w.-]+(?:/[\w.-]+)+\.\w+", absolute, command)


def test_quick_variants_and_skips():
    assert commands("pip install -e . && jaxauv reproduce   # study\npytest -q\n") == [
        "jaxauv reproduce   # study"
    ]
    assert quick_variant("jaxauv reproduce --out x  # c") == "jaxauv reproduce --out x --quick"
    assert quick_variant("jaxauv montecarlo s.toml --n 4096 --out o") == (
        "jaxauv montecarlo s.toml --out o --n 8 --duration 2"
    )
    assert quick_variant("jaxauv simulate ellipse_fuzzy --out o --duration 60") == (
        "jaxauv simulate ellipse_fuzzy --out o --duration 2"
    )
    assert repository_paths("jaxauv montecarlo experiments/studies/tanh_robustness.toml") == (
        f"jaxauv montecarlo {REPO}/experiments/studies/tanh_robustness.toml"
    )


@pytest.fixture(scope="module")
def fresh_env(tmp_path_factory) -> dict:
    """A new virtual environment with the project installed editable, and its ``PATH``."""
    venv = tmp_path_factory.mktemp("newcomer") / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "-e", str(REPO)]
    result = subprocess.run(pip, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env['PATH']}"
    env["VIRTUAL_ENV"] = str(venv)
    return env


@pytest.mark.slow
@needs_env
def test_readme_runs_from_outside_the_repository(fresh_env, tmp_path):
    work = tmp_path / "work"  # outside the repository: nothing of it is on the path here
    work.mkdir()
    blocks = readme_blocks(README.read_text(encoding="utf-8"))
    assert blocks, "README.md has no bash or python block"
    failures, ran = [], 0
    for number, (language, code) in enumerate(blocks, start=1):
        if language == "python":
            runs = [("python", [str(Path(fresh_env["VIRTUAL_ENV"]) / "bin" / "python"), "-"],
                     code)]
        else:
            runs = [(c, ["bash", "-c", repository_paths(quick_variant(c))], None)
                    for c in commands(code)]
        for shown, argv, stdin in runs:
            ran += 1
            result = subprocess.run(argv, input=stdin, cwd=work, env=fresh_env,
                                    capture_output=True, text=True, timeout=900)
            if result.returncode != 0:
                tail = (result.stderr or result.stdout).strip().splitlines()[-3:]
                failures.append(f"block {number} ({language}): {shown[:120]!r} -> "
                                f"exit {result.returncode}: {' | '.join(tail)}")
    assert ran, "no README command or example to run"
    assert not failures, f"{len(failures)} of {ran} README commands failed:\n" + "\n".join(
        failures)
