"""Where the project's data folders are: ``hardware/``, ``urdf/`` and ``calibration/`` sit beside the
package in a checkout (the project is installed editable from its clone)."""

from __future__ import annotations

import os
from pathlib import Path

from .errors import SetupError

ROOT = Path(os.environ.get("KHEPERA_S2R_HOME", Path(__file__).resolve().parent.parent))
HARDWARE = ROOT / "hardware"
URDF = ROOT / "urdf"
CALIBRATION = ROOT / "calibration"
LOGS = ROOT / "logs"
ARENAS = Path(__file__).resolve().parent / "sim" / "arenas"


def data_file(folder: Path, name: str) -> Path:
    path = folder / name
    if not path.is_file():
        raise SetupError(
            f"{path}: not found; install from a clone with 'pip install -e .' "
            "or set KHEPERA_S2R_HOME to the clone"
        )
    return path
