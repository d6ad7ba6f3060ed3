"""The folders on disk, pyproject's explicit package list and the installed names agree."""

import importlib
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def _source_packages():
    found = set()
    for top in ("envs", "baselines", "agents", "experiments"):
        for init in (ROOT / top).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT)
            found.add("ascent_gym." + ".".join(rel.parts))
    return found


def test_package_list_matches_folders():
    setuptools = PYPROJECT["tool"]["setuptools"]
    assert set(setuptools["packages"]) == _source_packages()
    for package, folder in setuptools["package-dir"].items():
        assert (ROOT / folder / "__init__.py").exists(), package
        assert package == "ascent_gym." + folder.replace("/", ".")


def test_installed_under_namespace_and_importable():
    for name in _source_packages():
        module = importlib.import_module(name)
        assert Path(module.__file__).resolve().is_relative_to(ROOT)


def test_no_torch_pin_and_required_dependencies():
    deps = PYPROJECT["project"]["dependencies"]
    names = {d.split(">")[0].split("=")[0].split("<")[0].strip() for d in deps}
    assert {"gymnasium", "stable-baselines3", "torch", "numpy", "scipy", "matplotlib"} <= names
    assert "torch" in deps  # unpinned
    assert PYPROJECT["project"]["scripts"]["ascent"] == "ascent_gym.experiments.cli:main"


def test_physics_modules_do_not_import_gymnasium():
    code = (
        "import sys; import ascent_gym.envs.dynamics, ascent_gym.envs.orbits, "
        "ascent_gym.envs.scenarios, ascent_gym.envs.scenario_files; "
        "print('gymnasium' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
