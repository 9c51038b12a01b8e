"""pybullet, imported without the build-time banner its C library prints on stderr at import
(it would precede every command's output)."""

import os
import sys


def _quiet_import():
    sys.stderr.flush()
    saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return pybullet


pb = _quiet_import()   # the module, as the simulator's modules call it
