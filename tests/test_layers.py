"""The house's layers: import-linter's contract (pyproject.toml) holds, and the contract itself
names every subpackage, so a new one cannot sit outside the layers unnoticed."""
from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_layers_contract_is_kept():
    lint = Path(sys.executable).with_name("lint-imports")
    out = subprocess.run([str(lint), "--config", str(ROOT / "pyproject.toml")], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-1000:]
    assert "1 kept, 0 broken" in out.stdout


def test_contract_names_every_subpackage():
    contract = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"][0]
    layers = set(contract["layers"])
    package = ROOT / "ocframe"
    found = {f"ocframe.{p.name}" for p in package.iterdir() if (p / "__init__.py").is_file()}
    found |= {f"ocframe.{p.stem}" for p in package.glob("*.py") if p.stem != "__init__"}
    assert found == layers


def test_no_module_imports_upwards_inside_a_function():
    """Deferred imports are allowed for start-up time only, and the contract sees them too (grimp
    reads every import statement); this guards the contract from being loosened to "ignore"."""
    contract = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"][0]
    assert not contract.get("ignore_imports")
