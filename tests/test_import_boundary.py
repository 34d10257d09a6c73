"""Honesty rule 1: the robot software never imports the simulator (where ground truth lives)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
# hardware/ may host emulators for its self-test (`legs hw selftest --sim`); it holds no ground truth.
ROBOT_PACKAGES = ["mapping", "nav", "skills", "behaviors"]


def _imported_modules(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module))
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) in (
            "import_module",
            "__import__",
        ):
            if node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
                out.append((node.lineno, node.args[0].value))
    return out


def _violations(package: str) -> list[str]:
    bad = []
    for path in sorted((REPO / package).rglob("*.py")):
        for lineno, mod in _imported_modules(path):
            if mod == "sim" or mod.startswith("sim."):
                bad.append(f"{path.relative_to(REPO)}:{lineno} imports {mod}")
    return bad


@pytest.mark.parametrize("package", ROBOT_PACKAGES)
def test_robot_software_never_imports_sim(package):
    assert (REPO / package).is_dir()
    assert _violations(package) == []


def test_checker_detects_a_sim_import(tmp_path, monkeypatch):
    """The check itself can fail: a planted import is found, in every spelling."""
    pkg = tmp_path / "mapping"
    pkg.mkdir()
    (pkg / "a.py").write_text("import sim.world\n")
    (pkg / "b.py").write_text("from sim.ground_truth import object_boxes_3d\n")
    (pkg / "c.py").write_text("import importlib\nimportlib.import_module('sim.scene')\n")
    monkeypatch.setattr(__import__(__name__), "REPO", tmp_path)
    assert len(_violations("mapping")) == 3


def test_robot_packages_load_without_sim_in_process():
    """Importing every robot-side module pulls in no sim module (catches indirect imports too)."""
    import subprocess
    import sys

    mods = [
        ".".join(p.relative_to(REPO).with_suffix("").parts).removesuffix(".__init__")
        for pkg in ROBOT_PACKAGES
        for p in sorted((REPO / pkg).rglob("*.py"))
        if p.name != "__main__.py"  # runs the CLI when imported
    ]
    code = (
        "import importlib, sys\n"
        f"for m in {mods!r}:\n    importlib.import_module(m)\n"
        "bad = sorted(m for m in sys.modules if m == 'sim' or m.startswith('sim.'))\n"
        "print(bad); sys.exit(1 if bad else 0)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
