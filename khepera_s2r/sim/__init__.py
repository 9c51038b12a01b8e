"""The simulator: arena files (``arena``), sensor models (``sensors``), the PyBullet world that
moves one or many robots and the simulated robot (``world``), the URDF (``urdf``), and the fake
Khepera: its firmware over a simulated robot (``fake_robot``) and its transports, a
pseudo-terminal and the ``khepera-sim://`` pyserial URL (``fake_link``)."""
