"""The one data structure every reader returns."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Recording:
    """Raw samples from one file, in the file's own axes and units.

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Time, seconds since the first sample (``arange(N)`` when the file has none).
    accel : numpy.ndarray, shape (N, 3)
        Accelerometer in ``conventions['accel_units']``.
    mag : numpy.ndarray, shape (N, 3)
        Magnetometer in ``conventions['mag_units']``.
    gyro : numpy.ndarray, shape (N, 3) or None
        Gyroscope, rad/s.
    source : str
        Path the data came from (used in messages).
    format : str
        ``csv``, ``npy``, ``parquet``, ``ulog``, ``dataflash``, ``rosbag``, ``motioncal`` ...
    conventions : dict
        Conventions the *format* defines (for example a ULog is specific force
        and Gauss). Keys as in :class:`ecompass.conventions.Conventions`;
        missing keys are unknown and get detected or taken from options.
    info : dict
        Reader notes for ``inspect``: topics or messages used, rates, counts of
        dropped samples, and free-text ``notes``.
    has_time : bool
        Whether ``t`` came from the file.
    """

    t: np.ndarray
    accel: np.ndarray
    mag: np.ndarray
    gyro: np.ndarray | None = None
    source: str = ""
    format: str = ""
    conventions: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    has_time: bool = True

    def __post_init__(self):
        self.t = np.asarray(self.t, float).reshape(-1)
        self.accel = np.asarray(self.accel, float).reshape(-1, 3)
        self.mag = np.asarray(self.mag, float).reshape(-1, 3)
        if self.gyro is not None:
            self.gyro = np.asarray(self.gyro, float).reshape(-1, 3)
        n = len(self.t)
        assert self.accel.shape[0] == n and self.mag.shape[0] == n, "reader returned ragged arrays"

    def __len__(self) -> int:
        return len(self.t)

    def subset(self, idx) -> "Recording":
        """Rows ``idx`` (a slice, boolean mask or index array) as a new Recording."""
        return Recording(self.t[idx], self.accel[idx], self.mag[idx],
                         None if self.gyro is None else self.gyro[idx],
                         self.source, self.format, dict(self.conventions), dict(self.info),
                         self.has_time)
