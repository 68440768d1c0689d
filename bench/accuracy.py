"""Accuracy benchmark: ecompass against the note's 2-D method, magcc and magcal, side by side.

A script, not a test: ``make bench`` (or ``python bench/accuracy.py``).
It needs the ``bench`` extra (``magcc``, ``magcal``); the library never
imports them.

Synthetic scenarios have a known calibration. Each is calibrated by every
method on the same samples; each calibration is then scored on a separate
test set (uniform heading, tilt uniform in 0-60 deg) by the RMS heading
error it leaves, divided by the error the *true* calibration leaves on the
same noisy test samples (the noise floor). 1.00 is perfect. Each scenario
is run with several seeds; the table shows the mean ratio and, for
ecompass, the worst seed.

Real recordings (BROAD trials with optical truth) are scored by the RMS
heading error on quasi-static samples with +x within 40 deg of level,
after removing one constant offset; the offset itself is shown too.
The PX4 and ROS logs are shown for what each tool does with them.

Fit time is measured on 10^6 samples (full sphere, 5 % outliers) in the
same run for every method.

Output: a Markdown table on stdout and in ``build/bench/accuracy.md``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
DATA = Path(os.environ.get("ECOMPASS_SHARED_DATA", ROOT.parent / "shared" / "data"))

from ecompass import pipeline  # noqa: E402
from ecompass.apply import apply_calibration  # noqa: E402
from ecompass.evaluate import heading_error, quasi_static, x_axis_elevation_deg  # noqa: E402
from ecompass.fit import CalibrationRefused, fit_calibration  # noqa: E402
from ecompass.fit import simulate as sim  # noqa: E402
from ecompass.fit.planar import note_2d_fit  # noqa: E402
from ecompass.heading import heading_deg  # noqa: E402
from ecompass.normalise import normalise  # noqa: E402
from ecompass.recording import Recording  # noqa: E402

FIELD = 0.5          # Gauss
INCLINATION = 60.0   # degrees
MAG_NOISE = 0.002    # Gauss per axis
ACCEL_NOISE = 0.003  # g per axis
N_CAL = 3000
N_TEST = 20000
TEST_TILT = 60.0     # degrees


# ------------------------------------------------------------------ peers


def peer_magcc(mag, field):
    """magcc's Levenberg-Marquardt ellipsoid fit, given the true field strength."""
    from magcc.magcc import calibrate_lm

    hi, si, _, _ = calibrate_lm(np.asarray(mag, float), float(field))
    return np.asarray(hi), np.asarray(si)


def peer_magcal(mag, field=None):
    """magcal's ellipsoid fit (the PyPI tool)."""
    from magcal.core import MagnetometerCalibrator

    c = MagnetometerCalibrator().ellipsoid_fit(np.asarray(mag, float))
    return np.asarray(c["center"]), np.asarray(np.real(c["transform_matrix"]))


# ------------------------------------------------------------------ scenarios


SCENARIOS = [
    # name, attitudes, options
    ("full sphere", "sphere", {}),
    ("calibration dance (random walk)", "walk", {"n": 6000}),
    ("tilts within +/-30 deg", "tilt30", {}),
    ("level vehicle (+/-3 deg), 6000 samples", "level", {"planar_soft": True, "n": 6000}),
    ("level vehicle (+/-3 deg), 3000 samples", "level", {"planar_soft": True}),
    ("5 % outliers", "sphere", {"outliers": 0.05}),
    ("60 samples only", "sphere", {"n": 60}),
    ("inclination 80 deg", "sphere", {"inclination": 80.0}),
    ("inclination 5 deg (equator)", "sphere", {"inclination": 5.0}),
    ("3 deg misalignment", "sphere", {"misalignment": 3.0}),
    ("25 % soft iron", "sphere", {"spread": 0.25}),
    ("uT units", "sphere", {"units": "ut"}),
]


def make_scenario(kind, seed, n=N_CAL, inclination=INCLINATION, spread=0.05, misalignment=0.0,
                  outliers=0.0, planar_soft=False, units="gauss"):
    rng = np.random.default_rng(seed)
    truth = sim.Truth(np.array([0.08, -0.05, 0.12]), sim.soft_iron(spread, seed, planar=planar_soft),
                      sim.rotation_deg(misalignment, seed) if misalignment else np.eye(3), FIELD, inclination)
    rot = {"sphere": lambda: sim.attitudes_sphere(n, rng),
           "walk": lambda: sim.attitudes_walk(n, rng),
           "tilt30": lambda: sim.attitudes_tilt(n, rng, 30.0),
           "level": lambda: sim.attitudes_level(n, rng, 3.0)}[kind]()
    down, raw, _ = sim.samples(rot, truth, rng, MAG_NOISE, ACCEL_NOISE, outliers, (0.05, 1.0))
    trng = np.random.default_rng(seed + 10_000)
    trot = sim.attitudes_test(N_TEST, trng, TEST_TILT)
    tdown, traw, _ = sim.samples(trot, truth, trng, MAG_NOISE, ACCEL_NOISE)
    href = sim.true_heading_deg(trot)
    scale = 100.0 if units == "ut" else 1.0
    return dict(down=down, raw=raw * scale, tdown=tdown, traw=traw * scale, href=href, truth=truth,
                scale=scale, units=units)


def _rms(e):
    e = (np.asarray(e) + 180.0) % 360.0 - 180.0
    return float(np.sqrt(np.mean(e ** 2)))


def score(sc, offset, matrix):
    """RMS heading error (degrees) on the test set with calibration (offset, matrix) in the data's units."""
    return _rms(heading_deg(sc["tdown"], apply_calibration(sc["traw"], offset, matrix)) - sc["href"])


def ecompass_fit(sc):
    """ecompass with default options, through the normaliser (units detected)."""
    if sc["units"] == "gauss":
        res = fit_calibration(sc["down"], sc["raw"])
        return res, res.offset, res.matrix
    # Raw readings in uT: detect the units as the command line would, then map back.
    rec = Recording(np.arange(len(sc["raw"])) * 0.01, sc["down"], sc["raw"], None, "synthetic", "npy",
                    {"accel_convention": "gravity", "accel_units": "g"})
    norm = normalise(rec)
    res = fit_calibration(norm.down, norm.mag)
    k = sc["scale"]       # calibration in Gauss applied to readings in uT: offset in uT
    return res, res.offset * k, res.matrix


def run_synthetic(seeds):
    rows = []
    for name, kind, opts in SCENARIOS:
        r = {"ours": [], "note": [], "magcc": [], "magcal": [], "floor": [], "model": set()}
        for seed in seeds:
            sc = make_scenario(kind, seed, **opts)
            t = sc["truth"]
            floor = score(sc, t.offset * sc["scale"], t.matrix)
            r["floor"].append(floor)
            res, b, m = ecompass_fit(sc)
            r["ours"].append(score(sc, b, m) / floor)
            r["model"].add(res.model + ("+align" if res.aligned else ""))
            try:
                b, m, _ = note_2d_fit(sc["down"], sc["raw"])
                r["note"].append(score(sc, b, m) / floor)
            except Exception:       # the note's method refuses data far from level
                r["note"].append(float("nan"))
            b, m = peer_magcc(sc["raw"], FIELD * sc["scale"])
            r["magcc"].append(score(sc, b, m) / floor)
            b, m = peer_magcal(sc["raw"])
            r["magcal"].append(score(sc, b, m) / floor)
        rows.append((name, r))
        print(f"  {name}: ecompass {np.mean(r['ours']):.3f}", file=sys.stderr)
    return rows


# ------------------------------------------------------------------ real data


def broad(name):
    base = DATA / "broad" / name
    norm, _ = pipeline.load_normalised(str(base) + ".csv", accel_convention="specific-force")
    truth = np.genfromtxt(str(base) + "_truth.csv", delimiter=",", names=True)
    gyr = np.genfromtxt(str(base) + "_gyr.csv", delimiter=",", names=True)
    gyro = np.column_stack([gyr["gx"], gyr["gy"], gyr["gz"]])
    quat = np.column_stack([truth["qw"], truth["qx"], truth["qy"], truth["qz"]])
    mask = quasi_static(norm.down, gyro) & (np.abs(x_axis_elevation_deg(quat)) < 40.0)
    return norm, truth["heading_x_deg"], mask


def _score_real(norm, ref, mask, b, m, rows=None):
    h = heading_deg(norm.down, apply_calibration(norm.mag, b, m))
    msk = mask.copy()
    if rows is not None:
        keep = np.zeros(len(msk), bool)
        keep[rows] = True
        msk &= keep
    e = heading_error(h, ref, msk)
    return e


#: BROAD 32: the magnet is attached from about 38.1 s to 95.4 s (DATA.md); scored with
#: 1.5 s margins so the attaching and removing themselves count in neither part.
MAGNET_ON, MAGNET_OFF, MARGIN = 38.1, 95.4, 1.5


def run_real():
    rows = []
    notes = []
    for name, label in (("01_undisturbed_slow_rotation_A", "BROAD 01 (undisturbed, whole sphere)"),
                        ("32_disturbed_attached_magnet_1cm", "BROAD 32 (magnet attached 38-95 s)")):
        if not (DATA / "broad" / (name + ".csv")).exists():
            continue
        norm, ref, mask = broad(name)
        t0 = time.perf_counter()
        run = pipeline.calibrate(norm)
        t_ours = time.perf_counter() - t0
        cals = {"none": (np.zeros(3), np.eye(3)),
                "ecompass": (run.calibration.offset, run.calibration.matrix)}
        try:
            b, m, _ = note_2d_fit(norm.down, norm.mag)
            cals["note 2-D"] = (b, m)
        except Exception:
            cals["note 2-D"] = None
        field = float(np.median(np.linalg.norm(norm.mag, axis=1)))
        cals["magcc LM"] = peer_magcc(norm.mag, field)
        cals["magcal"] = peer_magcal(norm.mag)
        parts = [("whole recording", np.ones(len(mask), bool), cals)]
        if name.startswith("32"):
            t = norm.t
            off = (t < MAGNET_ON - MARGIN) | (t > MAGNET_OFF + MARGIN)
            on = (t > MAGNET_ON + MARGIN) & (t < MAGNET_OFF - MARGIN)
            parts.append(("undisturbed part", off, cals))
            # ecompass can calibrate the magnet segment on its own (--segment).
            k = next(i + 1 for i, sg in enumerate(run.segments) if sg.state != run.segments[0].state)
            r2 = pipeline.calibrate(norm, segment=k)
            cals2 = dict(cals, ecompass=(r2.calibration.offset, r2.calibration.matrix))
            parts.append((f"magnet part (ecompass --segment {k})", on, cals2))
            notes.append("BROAD 32 segments found: " + "; ".join(sg.describe(i + 1) for i, sg in
                                                               enumerate(run.segments))
                         + f". Segment {k} alone: offset "
                         + ", ".join(f"{x:+.3f}" for x in r2.calibration.offset) + " G (DATA.md, from the "
                         "reference: -0.066, -0.013, +0.578 G).")
        for part, sel, cs in parts:
            res = {}
            for k, v in cs.items():
                res[k] = None if v is None else heading_error(
                    heading_deg(norm.down, apply_calibration(norm.mag, *v)), ref, mask & sel)
            rows.append((f"{label}: {part}", res))
        q = run.calibration.quality
        notes.append(f"{label}: ecompass chose `{run.calibration.model}`"
                     + (" with alignment" if run.calibration.extra.get("aligned") else " without alignment")
                     + f", {len(run.segments)} segment(s), residual {q['residual_before_pct']:.2f} % -> "
                     f"{q['residual_after_pct']:.2f} %, coverage {q['coverage_pct']:.0f} %, "
                     f"dip spread {q['dip_spread_deg']:.2f} deg, fit {t_ours:.2f} s.")
        print(f"  {label}: ecompass {rows[-1][1]['ecompass'].rms:.2f} deg", file=sys.stderr)
    return rows, notes


def run_logs():
    """PX4 and ROS: what each tool does with them."""
    out = []
    px4 = DATA / "px4" / "sample_ulg.csv"
    if px4.exists():
        norm, _ = pipeline.load_normalised(str(px4), accel_convention="specific-force", frame="z-down")
        ref = np.genfromtxt(str(DATA / "px4" / "sample_ulg_ref_estimator.csv"), delimiter=",", names=True)
        mask = np.ones(len(norm.t), bool)
        line = {}
        try:
            run = pipeline.calibrate(norm)
            line["ecompass"] = f"{run.calibration.model}"
        except CalibrationRefused as e:
            line["ecompass"] = "refused: " + e.reasons[-1].split(":")[0]
        line["none"] = heading_error(heading_deg(norm.down, norm.mag), ref["heading_x_deg"], mask)
        field = float(np.median(np.linalg.norm(norm.mag, axis=1)))
        b, m = peer_magcc(norm.mag, field)
        line["magcc LM"] = heading_error(heading_deg(norm.down, apply_calibration(norm.mag, b, m)),
                                         ref["heading_x_deg"], mask)
        b, m = peer_magcal(norm.mag)
        line["magcal"] = heading_error(heading_deg(norm.down, apply_calibration(norm.mag, b, m)),
                                       ref["heading_x_deg"], mask)
        b, m, _ = note_2d_fit(norm.down, norm.mag)
        line["note 2-D"] = heading_error(heading_deg(norm.down, apply_calibration(norm.mag, b, m)),
                                         ref["heading_x_deg"], mask)
        out.append(("PX4 sample.ulg (28 deg of heading; reference: onboard estimator)", line))
    ros = DATA / "ros1" / "phidgets_upside_down.csv"
    if ros.exists():
        norm, _ = pipeline.load_normalised(str(ros), accel_convention="specific-force", frame="z-up")
        run = pipeline.calibrate(norm)
        q = run.calibration.quality
        out.append(("ROS1 Phidgets upside down (~250 deg of heading, no reference)",
                    {"ecompass": f"{run.calibration.model}, heading coverage "
                                 f"{q['rotation_coverage_deg']['vertical']:.0f} deg, offset "
                                 + ", ".join(f"{x:+.3f}" for x in run.calibration.offset) + " G"}))
    return out


def run_timing(n=1_000_000, seed=7):
    rng = np.random.default_rng(seed)
    truth = sim.Truth(np.array([0.08, -0.05, 0.12]), sim.soft_iron(0.05, seed), np.eye(3), FIELD, INCLINATION)
    down, raw, _ = sim.samples(sim.attitudes_sphere(n, rng), truth, rng, MAG_NOISE, ACCEL_NOISE, 0.05, (0.05, 1.0))
    times = {}
    t0 = time.perf_counter()
    fit_calibration(down, raw)
    times["ecompass auto (robust)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    peer_magcc(raw, FIELD)
    times["magcc LM"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    peer_magcal(raw)
    times["magcal ellipsoid"] = time.perf_counter() - t0
    return n, times


# ------------------------------------------------------------------ table


def _f(x, fmt="{:.2f}"):
    return "-" if x is None or not np.isfinite(x) else fmt.format(x)


def table(synth, real, logs, timing, seeds) -> str:
    L = []
    L.append(f"Synthetic: {N_CAL} calibration samples unless stated, field {FIELD} G, inclination "
             f"{INCLINATION:.0f} deg, noise {MAG_NOISE} G and {ACCEL_NOISE} g per axis, hard iron "
             f"(0.08, -0.05, 0.12) G, 5 % symmetric soft iron unless stated; test set {N_TEST} samples, "
             f"tilt 0-{TEST_TILT:.0f} deg. Ratio = RMS heading error / noise floor (true calibration), "
             f"mean of {len(seeds)} seeds (ecompass: worst seed in brackets).")
    L.append("")
    L.append("| scenario | floor (deg) | ecompass auto | model chosen | note 2-D | magcc LM | magcal |")
    L.append("|---|---|---|---|---|---|---|")
    for name, r in synth:
        L.append(f"| {name} | {np.mean(r['floor']):.2f} | **{np.mean(r['ours']):.3f}** "
                 f"({np.max(r['ours']):.3f}) | {', '.join(sorted(r['model']))} | "
                 f"{_f(np.nanmean(r['note']) if np.isfinite(r['note']).any() else None)} | "
                 f"{np.mean(r['magcc']):.2f} | {np.mean(r['magcal']):.2f} |")
    L.append("")
    L.append("Real recordings: RMS heading error (deg) against the optical reference on quasi-static samples "
             "with +x within 40 deg of level, after removing one constant offset (the offset in brackets).")
    L.append("")
    L.append("| recording | no calibration | ecompass auto | note 2-D | magcc LM | magcal |")
    L.append("|---|---|---|---|---|---|")
    rows, notes = real
    for label, res in rows:
        cells = []
        for k in ("none", "ecompass", "note 2-D", "magcc LM", "magcal"):
            e = res.get(k)
            cells.append("-" if e is None or e.n == 0 else f"{e.rms:.2f} ({e.offset:+.1f})")
        L.append(f"| {label} | " + " | ".join(cells) + " |")
    L.append("")
    for n in notes:
        L.append("- " + n)
    for label, line in logs:
        parts = []
        for k, v in line.items():
            if hasattr(v, "rms"):
                parts.append(f"{k}: {v.rms:.1f} deg RMS after offset, offset {v.offset:+.1f} deg")
            else:
                parts.append(f"{k}: {v}")
        L.append(f"- {label}: " + "; ".join(parts) + ".")
    L.append("")
    n, times = timing
    L.append(f"Fit time on {n:,} samples (full sphere, 5 % outliers), same run: "
             + ", ".join(f"{k} {v:.2f} s" for k, v in times.items()) + ".")
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "build" / "bench" / "accuracy.md"))
    ap.add_argument("--no-timing", action="store_true")
    args = ap.parse_args(argv)
    seeds = list(range(args.seeds))
    print("synthetic scenarios ...", file=sys.stderr)
    synth = run_synthetic(seeds)
    print("real recordings ...", file=sys.stderr)
    real = run_real()
    logs = run_logs()
    timing = (0, {}) if args.no_timing else run_timing()
    text = table(synth, real, logs, timing, seeds)
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
