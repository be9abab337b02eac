"""A fresh clone works from the README's first two commands: a clean
`git clone` with no ../shared beside it, a new virtual environment, the
commands as README.md gives them (the test command on a subset of the
suite, so that CI does not run the suite twice)."""

import os
import re
import shutil
import subprocess
import sys

import pytest

from conftest import REPO

pytestmark = pytest.mark.slow
QUICK_TESTS = "tests/test_cli.py tests/test_bad_input.py"


def readme_commands():
    """The first two shell commands of README.md: render, then install and test."""
    text = (REPO / "README.md").read_text()
    blocks = re.findall(r"```(?:sh|bash|console)?\n(.*?)```", text, flags=re.S)
    commands = [line.strip() for block in blocks for line in block.splitlines()
                if line.strip().startswith("pip install")]
    return commands[:2]


def run(command, cwd, env):
    result = subprocess.run(command, shell=True, cwd=cwd, env=env, capture_output=True, text=True,
                            timeout=1500)
    assert result.returncode == 0, f"{command}\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return result


@pytest.mark.skipif(not (REPO / ".git").exists() or shutil.which("git") is None,
                    reason="needs the git checkout")
def test_readme_first_two_commands_in_a_fresh_clone(tmp_path):
    render, test = readme_commands()
    assert render == "pip install . && python -m clrender render"
    assert test == 'pip install ".[test]" && python -m pytest -q -p no:cacheprovider'
    clone = tmp_path / "clrender"
    subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True, timeout=300)
    assert not (clone.parent / "shared").exists()
    subprocess.run([sys.executable, "-m", "venv", str(tmp_path / "venv")], check=True, timeout=300)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PATH"] = f"{tmp_path / 'venv' / 'bin'}{os.pathsep}{env['PATH']}"
    env["VIRTUAL_ENV"] = str(tmp_path / "venv")

    result = run(render, clone, env)
    wrote = [line for line in result.stderr.splitlines() if line.startswith("wrote ")]
    assert wrote and str(clone / "showcase.exr") in wrote[0]
    assert (clone / "showcase.exr").stat().st_size > 0
    # From any directory too: the default scene is package data, not a path in the clone.
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    run("python -m clrender render --quiet --png --set film.width=60 --set film.height=40", elsewhere, env)
    assert (elsewhere / "showcase.exr").exists() and (elsewhere / "showcase.png").exists()

    result = run(f"{test} {QUICK_TESTS}", clone, env)
    summary = result.stdout.strip().splitlines()[-1]
    assert "passed" in summary and "failed" not in summary and "error" not in summary, summary


@pytest.mark.skipif(not (REPO / ".git").exists() or shutil.which("git") is None,
                    reason="needs the git checkout")
def test_the_wheel_ships_every_data_file_without_a_setuptools_warning(tmp_path):
    """`pip install .` builds a wheel: it must carry every kernel, shader
    and scene file of the checkout, and setuptools must not warn that a
    data folder is importable but not listed (pyproject.toml)."""
    import zipfile
    clone = tmp_path / "clrender"
    subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True, timeout=300)
    result = run(f"{sys.executable} -m pip wheel --no-deps -v -w {tmp_path / 'wheel'} .", clone, dict(os.environ))
    output = result.stdout + result.stderr
    assert "absent from the `packages` configuration" not in output
    assert "BuildBackendWarning" not in output
    [wheel] = (tmp_path / "wheel").glob("clrender-*.whl")
    shipped = set(zipfile.ZipFile(wheel).namelist())
    tracked = subprocess.run(["git", "ls-files", "cl_kernels", "glsl", "scenes"], cwd=clone, check=True,
                             capture_output=True, text=True).stdout.split()
    data = [f for f in tracked if not f.endswith(".py")]
    missing = [f for f in data if f"clrender/{f}" not in shipped]
    assert data and not missing, missing
