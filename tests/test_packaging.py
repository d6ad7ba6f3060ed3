"""The folders on disk, pyproject's explicit package list and the installed names agree."""

import importlib
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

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


PHYSICS_MODULES = (
    "bodies",
    "dynamics",
    "orbits",
    "vehicles",
    "scenarios",
    "scenario_files",
    "targeting",
    "dispersions",
    "monte_carlo",
    "ignition",
    "insertion",
    "validation",
)


def test_physics_modules_do_not_import_gymnasium():
    """The simulation stays apart from the Gym shell (the package __init__ registers the env)."""
    import ast

    for name in PHYSICS_MODULES:
        tree = ast.parse((ROOT / "envs" / f"{name}.py").read_text())
        imported = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                imported.add(node.module.split(".")[0])
                if node.module.startswith("ascent_gym.envs."):
                    assert node.module.rsplit(".", 1)[1] in PHYSICS_MODULES, (name, node.module)
        assert "gymnasium" not in imported, name


@pytest.mark.slow
def test_registration_in_a_fresh_interpreter():
    code = (
        "import gymnasium as gym; import ascent_gym.envs; "
        "e = gym.make('AscentEnv-v0'); o, _ = e.reset(seed=0); "
        "print(o.shape, e.spec.max_episode_steps)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(8,) 1500"
    code = (
        "import gymnasium as gym; e = gym.make('ascent_gym.envs:AscentEnv-v0'); "
        "print(e.unwrapped.config.scenario.name)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "falcon9-leo200"
