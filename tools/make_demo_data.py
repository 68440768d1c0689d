"""Build the bundled demo dataset from BROAD trial 01 (run from the project root).

Keeps every 16th row (285.7 Hz -> 17.9 Hz, 3559 rows) of the sensor data, the
gyro, and the optical reference's heading of +x and elevation of +x.
"""
import sys

import numpy as np

sys.path.insert(0, "src")
from ecompass.evaluate import x_axis_elevation_deg  # noqa: E402

SRC = "../shared/data/broad/01_undisturbed_slow_rotation_A"
OUT = "src/ecompass/data/broad_01_demo.csv"
STEP = 16

imu = np.genfromtxt(SRC + ".csv", delimiter=",", skip_header=1)
gyr = np.genfromtxt(SRC + "_gyr.csv", delimiter=",", skip_header=1)
ref = np.genfromtxt(SRC + "_truth.csv", delimiter=",", skip_header=1)
elev = x_axis_elevation_deg(ref[:, 4:8], up_is_z=True)
rows = np.column_stack([imu[:, :7], gyr[:, 1:4], ref[:, 8], elev])[::STEP]
header = "t,ax,ay,az,mx,my,mz,gx,gy,gz,ref_heading_x_deg,ref_x_elevation_deg"
fmt = ["%.4f"] + ["%.6f"] * 9 + ["%.3f", "%.3f"]
np.savetxt(OUT, rows, delimiter=",", header=header, comments="", fmt=fmt)
print(f"wrote {OUT}: {len(rows)} rows")
