"""khepera-s2r: evolve neurogenetic controllers for the Khepera robot in PyBullet and run them
on the real robot over its serial protocol.

Packages: ``sim`` (arena, sensors, world, the sim-backed fake robot), ``control`` (programs,
perceptrons, runner, the episode loop), ``evolve`` (the generational loop), ``hardware``
(protocol, driver). Importing the package registers the fake robot's ``khepera-sim://`` URL with
pyserial, so ``SerialRobot("khepera-sim://?arena=paper")`` needs no other import.
"""

__version__ = "0.1.0"


def _register_khepera_sim_url() -> None:
    """pyserial finds a scheme's handler as the module ``<package>.protocol_<scheme>`` of a package
    in ``serial.protocol_handler_packages``. No file can carry the hyphen of ``khepera-sim``, so a
    small module entered under that name hands the URL to the fake robot (``sim.fake_link``),
    which is imported only when such a URL is opened."""
    import sys
    import types

    import serial

    def serial_class_for_url(url):
        from .sim.fake_link import serial_class_for_url as handler
        return handler(url)

    module = types.ModuleType(f"{__name__}.protocol_khepera-sim")
    module.serial_class_for_url = serial_class_for_url
    sys.modules.setdefault(module.__name__, module)
    if __name__ not in serial.protocol_handler_packages:
        serial.protocol_handler_packages.append(__name__)


_register_khepera_sim_url()
