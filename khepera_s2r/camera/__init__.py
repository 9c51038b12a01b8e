"""The overhead camera as the real robot's ground truth: printed ArUco markers (``setup``,
``sheet``), a synthetic camera that films logged runs (``model``, ``film``), the tracker
(``track``), camera calibration (``calibrate``) and merging a tracked video into a deploy log
(``merge``). Nothing here needs PyBullet."""
