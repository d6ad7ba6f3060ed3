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


#: The layers, bottom up, and the packages each may import from (imports go down only).
LAYERS = {
    "ascent_gym.envs.physics": ("ascent_gym.envs.physics",),
    "ascent_gym.envs.targeting": ("ascent_gym.envs.physics", "ascent_gym.envs.targeting"),
    "ascent_gym.envs.task": (
        "ascent_gym.envs.physics",
        "ascent_gym.envs.targeting",
        "ascent_gym.envs.task",
    ),
    "ascent_gym.envs.shells": ("ascent_gym.envs",),
    "ascent_gym.baselines": ("ascent_gym.envs", "ascent_gym.baselines"),
    "ascent_gym.agents": ("ascent_gym.envs", "ascent_gym.baselines", "ascent_gym.agents"),
}
#: Third-party packages a layer must not load, checked in a fresh interpreter.
FORBIDDEN = {
    "ascent_gym.envs.physics": ("gymnasium", "torch", "ascent_gym.envs.task"),
    "ascent_gym.envs.targeting": ("gymnasium", "torch", "ascent_gym.envs.task"),
    "ascent_gym.envs.task": ("gymnasium", "torch", "ascent_gym.envs.shells"),
}


def _modules(package):
    folder = ROOT / package.removeprefix("ascent_gym.").replace(".", "/")
    return sorted(
        f"{package}.{p.stem}" if p.stem != "__init__" else package for p in folder.glob("*.py")
    )


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_lower_layers_load_neither_gymnasium_nor_torch_at_run_time(package):
    """Importing every module of a layer, alone in a fresh interpreter, loads nothing above it."""
    code = (
        "import sys, importlib\n"
        f"for name in {_modules(package)!r}:\n"
        "    importlib.import_module(name)\n"
        f"print(sorted(m for m in {FORBIDDEN[package]!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", (package, out.stdout)


def _layer_of(module):
    return max(
        (p for p in LAYERS if module == p or module.startswith(p + ".")), key=len, default=None
    )


def test_imports_go_down_the_layers_only():
    """Every ``ascent_gym`` import in a layer's source names a layer at or below it."""
    import ast

    bad = []
    for package, allowed in LAYERS.items():
        for name in _modules(package):
            path = ROOT / (name.removeprefix("ascent_gym.").replace(".", "/") + ".py")
            if not path.exists():
                path = path.with_suffix("") / "__init__.py"
            for node in ast.walk(ast.parse(path.read_text())):
                targets = []
                if isinstance(node, ast.Import):
                    targets = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module:
                    targets = [node.module]
                for target in targets:
                    if target.startswith("ascent_gym") and not any(
                        target == a or target.startswith(a + ".") for a in allowed
                    ):
                        if target != "ascent_gym.envs":  # the package itself: ENV_ID
                            bad.append(f"{name} imports {target}")
    assert bad == []


@pytest.mark.slow
def test_registration_follows_gymnasium_in_either_import_order():
    """``import ascent_gym.envs`` before or after gymnasium: the env is registered either way."""
    for code in (
        "import ascent_gym.envs, gymnasium as g; print('AscentEnv-v0' in g.registry)",
        "import gymnasium as g, ascent_gym.envs; print('AscentEnv-v0' in g.registry)",
        "import ascent_gym.envs.physics.dynamics, sys; print('gymnasium' not in sys.modules)",
        "from ascent_gym.envs.shells.ascent import AscentEnv; import gymnasium as g; "
        "print('AscentEnv-v0' in g.registry)",
    ):
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        )
        assert out.stdout.strip() == "True", code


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
