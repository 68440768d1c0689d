"""Run the bad-input corpus (tests/badinputs.py): every case ends cleanly.

A clean outcome is exit 0 with a correct result (a heading file with headings
in [0, 360) or NaN, a calibration file the loader accepts), or exit 2 with
exactly one ``error:`` line on stderr. Always: no exception escapes, no
partial or temporary output is left, and every input is byte-for-byte as it
was.
"""
from __future__ import annotations

import re

import numpy as np
import pytest

from badinputs import CALIBRATION, HEADING, TEXT, all_cases
from conftest import DATA
from ecompass import calfile
from ecompass.cli import main

CASES = [pytest.param(c, id=c.id, marks=[pytest.mark.xfail(reason=c.xfail, strict=False)] if c.xfail else [])
         for c in all_cases(DATA)]


def _paths(tmp, argv):
    def sub(m):
        key = m.group(1)
        if key == "missing/":
            return str(tmp / "no-such-folder") + "/"
        if key == "folder/":
            (tmp / "a-folder").mkdir(exist_ok=True)
            return str(tmp / "a-folder") + "/"
        if key == "out":
            return str(tmp / "out")
        return str(tmp / key)

    return [re.sub(r"\{([^}]*)\}", sub, a) for a in argv]


def _run(argv):
    try:
        return main(argv)
    except SystemExit as e:  # argparse: usage line and one error line, exit 2
        return e.code


def _check_heading(path):
    names = path.read_text().splitlines()[0].split(",")
    assert "heading_deg" in names
    h = np.genfromtxt(path, delimiter=",", names=True, ndmin=1)["heading_deg"]
    finite = h[np.isfinite(h)]
    assert np.all((finite >= 0) & (finite < 360)), finite[(finite < 0) | (finite >= 360)]


@pytest.mark.parametrize("case", CASES)
def test_bad_input_ends_cleanly(case, tmp_path, capsys):
    inputs = {}
    for name, content in case.files.items():
        data = content() if callable(content) else content
        (tmp_path / name).write_bytes(data)
        inputs[name] = data
    before = set(p.name for p in tmp_path.iterdir())
    rc = _run(_paths(tmp_path, case.argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in err, err
    assert rc in case.statuses, f"exit {rc}, expected {case.statuses}:\n{err[-2000:]}"
    if rc == 2:
        errors = [ln for ln in err.splitlines() if "error:" in ln]
        assert len(errors) == 1, err[-2000:]
        assert len(errors[0]) < 1000, errors[0][:300]
    for name, data in inputs.items():
        assert (tmp_path / name).read_bytes() == data, f"input {name} was changed"
    left = set(p.name for p in tmp_path.iterdir()) - before - {"a-folder"}
    assert not [n for n in left if n.endswith(".tmp")], left
    result = tmp_path / "out"
    if rc != 0:
        assert not result.exists(), "partial output left after a refusal"
        return
    if result.exists():
        if case.output == HEADING:
            _check_heading(result)
        elif case.output == CALIBRATION:
            calfile.load(str(result))
        elif case.output == TEXT:
            assert result.stat().st_size > 0
