"""`ecompass heading -o`: the CSV text is printf's, and `.parquet` holds the same rows as typed columns."""
import io

import numpy as np
import pyarrow.parquet as pq

from conftest import shared
from ecompass.cli import main

BROAD32 = "broad/32_disturbed_attached_magnet_1cm.csv"


def test_parquet_and_csv_outputs_agree(tmp_path):
    data = shared(BROAD32)
    csv, par = tmp_path / "h.csv", tmp_path / "h.parquet"
    assert main(["heading", data, "--accel-convention", "specific-force", "-o", str(csv)]) == 0
    assert main(["heading", data, "--accel-convention", "specific-force", "-o", str(par)]) == 0
    t = pq.read_table(par)
    assert t.column_names == ["t", "roll_deg", "pitch_deg", "heading_deg", "qw", "qx", "qy", "qz", "mag_disturbed"]
    assert all(str(f.type) == "double" for f in t.schema)
    cols = {k: t.column(k).to_numpy() for k in t.column_names}
    # The CSV is exactly np.savetxt's text of the Parquet values.
    buf = io.StringIO()
    buf.write(",".join(cols) + "\n")
    np.savetxt(buf, np.column_stack(list(cols.values())), delimiter=",", fmt=["%.6f"] + ["%.4f"] * 7 + ["%.0f"])
    assert csv.read_text() == buf.getvalue()
    assert len(cols["t"]) > 1000 and not list(tmp_path.glob(".*.tmp"))
