"""Heading under motion: ecompass fused against VQF, imufusion and the per-sample heading.

A script, not a test: ``make bench-fusion`` (or ``python bench/fusion.py``).
It needs the ``fusion`` extra (``vqf``) and the ``bench`` extra (``imufusion``).

For each BROAD trial in ``../shared/data/broad`` (01: undisturbed; 32: a
magnet attached 1 cm from the sensor from 38 to 95 s) it scores, side by
side in one run:

- ecompass fused: ``ecompass calibrate`` on the trial with its gyro columns
  joined inline (so the gyro ranks the candidate models,
  :mod:`ecompass.calibration_gyro_ranking`), then ``heading --cal --gyro``
  with the gyro sidecar, through the very calls the CLI makes
  (:func:`ecompass.pipeline.load_for_calibration`, :func:`ecompass.pipeline.calibrate`,
  the calibration file, :func:`ecompass.heading_run.heading_of_file`); the
  distorted form is written to ``build/bench/fusion/`` and run the same way;
- offline VQF (``vqf.offlineVQF``) and online VQF (``vqf.VQF``, defaults) on
  the magnetometer as recorded (or as distorted);
- x-io Fusion (``imufusion.Ahrs``, README defaults);
- the per-sample tilt heading (accelerometer + calibrated magnetometer).

Each is scored with BROAD's metric (:mod:`ecompass.orientation_error`): RMS
heading and total error of the earth-frame error quaternion over the
``movement`` mask of ``<trial>_truth.csv``. The per-sample heading has only
a heading (no full orientation from a moving accelerometer that means
anything), so it is scored as the TRIAD quaternion.

"distorted" adds a seeded hard iron (0.1-0.4 G) and soft iron (10-25 %) to
the trial's magnetometer, the uncalibrated sensor of every hobby IMU; the
same distortion is used for every method.

"distorted" is one sensor: the same seeded distortion for every trial. Where
a trial's own calibration is refused, its heading takes the sensor's
calibration from trial 01, as a user would (with seed 7 trial 32 calibrates
on its own).

Time: the filter stage (:func:`ecompass.fuse` on normalised arrays) and the
whole heading stage (:func:`ecompass.heading_run.run_heading` with the
calibration) against ``vqf.offlineVQF`` on the same samples, in turns in the
same run (best of 5; wall clock and CPU time); and ``ecompass heading`` end
to end on 10^6 synthetic rows.

``--floor`` adds what the distorted trial 01 can reach (:func:`floor`): the true inverse of the added
distortion, and every model fitted with and without the alignment on the distorted and the recorded field.

Output: a Markdown table on stdout and in ``build/bench/fusion.md``.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
DATA = Path(os.environ.get("ECOMPASS_SHARED_DATA", ROOT.parent / "shared" / "data"))

from ecompass import calfile, heading_run, pipeline  # noqa: E402
from ecompass import quaternion as quat  # noqa: E402
from ecompass.fit import CalibrationRefused  # noqa: E402
from ecompass.fusion import fuse  # noqa: E402
from ecompass.orientation_error import error_angles_deg, orientation_error  # noqa: E402

TRIALS = ["01_undisturbed_slow_rotation_A", "32_disturbed_attached_magnet_1cm"]
G0 = 9.80665


def distortion(seed: int):
    """Seeded hard iron (Gauss) and soft iron matrix: 0.1-0.4 G offset, 10-25 % scale/shear."""
    rng = np.random.default_rng(seed)
    direction = rng.normal(size=3)
    b = direction / np.linalg.norm(direction) * rng.uniform(0.1, 0.4)
    a = np.eye(3) + np.diag(rng.uniform(-0.25, 0.25, 3))
    off = rng.uniform(-0.1, 0.1, (3, 3))
    a = a + (off + off.T) / 2 * (1 - np.eye(3))
    return b, a


def load(name: str, distort_seed=None):
    """Arrays of a trial: t (s), accelerometer (g), magnetometer (G, distorted when seeded), gyro (rad/s), truth."""
    base = DATA / "broad" / name
    tab = np.loadtxt(f"{base}.csv", delimiter=",", skiprows=1)
    gyr = np.loadtxt(f"{base}_gyr.csv", delimiter=",", skiprows=1)[:, 1:]
    truth = np.loadtxt(f"{base}_truth.csv", delimiter=",", skiprows=1)
    mag = tab[:, 4:7]
    if distort_seed is not None:
        b, a = distortion(distort_seed)
        mag = mag @ a.T + b
    return tab[:, 0], tab[:, 1:4], mag, gyr, truth[:, 4:8], truth[:, 9] > 0


def trial_files(name: str, distort_seed=None):
    """The trial's data and gyro files: as recorded (in place), or distorted copies under build/bench."""
    base = DATA / "broad" / name
    if distort_seed is None:
        return str(base) + ".csv", str(base) + "_gyr.csv"
    out = ROOT / "build" / "bench" / "fusion"
    out.mkdir(parents=True, exist_ok=True)
    path, gpath = out / f"{name}_distorted{distort_seed}.csv", out / f"{name}_distorted{distort_seed}_gyr.csv"
    t, acc, mag, gyr, _, _ = load(name, distort_seed)
    np.savetxt(path, np.column_stack([t, acc, mag]), delimiter=",", fmt="%.6f", header="t,ax,ay,az,mx,my,mz",
               comments="")
    np.savetxt(gpath, np.column_stack([t, gyr]), delimiter=",", fmt="%.6f", header="t,gx,gy,gz", comments="")
    return str(path), str(gpath)


def with_gyro_inline(path: str, gpath: str) -> str:
    """The trial's table with the gyro sidecar's columns joined onto each row, under build/bench/fusion."""
    out = ROOT / "build" / "bench" / "fusion" / (Path(path).stem + "_with_gyro.csv")
    out.parent.mkdir(parents=True, exist_ok=True)
    tab = np.loadtxt(path, delimiter=",", skiprows=1)
    gyr = np.loadtxt(gpath, delimiter=",", skiprows=1)
    np.savetxt(out, np.column_stack([tab, gyr[:, 1:]]), delimiter=",", fmt="%.6f",
               header="t,ax,ay,az,mx,my,mz,gx,gy,gz", comments="")
    return str(out)


def ecompass_calibrate(path: str):
    """``ecompass calibrate PATH -o CAL.json``, through the calls the CLI makes; None when it refuses."""
    norm, _ = pipeline.load_for_calibration(path)
    try:
        result = pipeline.calibrate(norm)
    except CalibrationRefused as e:
        return None, e.summary
    cal_path = ROOT / "build" / "bench" / "fusion" / (Path(path).stem + "_cal.json")
    cal_path.parent.mkdir(parents=True, exist_ok=True)
    calfile.save(result.calibration, str(cal_path))
    return calfile.load(str(cal_path)), str(cal_path)


def ecompass_heading(path, gpath, cal, cal_path, mode="offline", fusion="auto"):
    """``ecompass heading PATH --cal CAL.json --gyro GYR.csv --earth enu``, through the CLI's calls."""
    run, _, lines = heading_run.heading_of_file(path, cal, cal_path, gpath, fusion=fusion, earth="enu", mode=mode)
    return run, lines


def imufusion_quat(t, acc, mag, gyr):
    """x-io Fusion with its README's example settings (gain 0.5, 2000 deg/s, rejections 10 deg, 5 s), to ENU.

    Its earth frame is NWU (the settings' convention did not change the output of 1.3.3 here), turned
    into ENU by +90 deg about the vertical.
    """
    import imufusion

    rate = 1.0 / float(np.median(np.diff(t)))
    ahrs = imufusion.Ahrs()
    ahrs.set_settings(imufusion.AhrsSettings(sample_rate=rate, convention=imufusion.CONVENTION_NWU, gain=0.5,
                                             gyroscope_range=2000.0, acceleration_rejection=10.0,
                                             magnetic_rejection=10.0, rejection_timeout=5.0))
    ahrs.set_sample_period(1.0 / rate)
    q = np.empty((len(t), 4))
    gd = np.ascontiguousarray(np.degrees(gyr))   # imufusion wants deg/s, g, any field unit
    a = np.ascontiguousarray(acc)
    m = np.ascontiguousarray(mag)
    for k in range(len(t)):
        ahrs.update(gd[k], a[k], m[k])
        q[k] = ahrs.get_quaternion()
    return quat.multiply(quat.from_axis_angle([0, 0, 1], np.pi / 2), q)


def score(q, ref, mv):
    """BROAD's heading and total RMS error over the movement mask, and the heading RMS after removing
    the trial's one constant heading offset (the reference frame is aligned with magnetic north only to
    within about -2...+3 deg, DATA.md)."""
    e = orientation_error(q, ref, mv)
    h, _, _ = error_angles_deg(q, ref)
    h = h[mv & np.isfinite(h)]
    off = np.degrees(np.angle(np.mean(np.exp(1j * np.radians(h))))) if h.size else np.nan
    r = (h - off + 180.0) % 360.0 - 180.0
    return e.heading_rms_deg, e.total_rms_deg, float(np.sqrt(np.mean(r ** 2))) if h.size else np.nan


def run_trial(name, distort_seed=None, with_imufusion=True, sensor_cal=None):
    """Every method on one trial; ``sensor_cal`` is ``(cal, path)`` of the same sensor's calibration
    from another recording, used (as a user would) when this recording's own calibration is refused."""
    import vqf

    t, acc, mag, gyr, ref, mv = load(name, distort_seed)
    path, gpath = trial_files(name, distort_seed)
    ts = float(np.median(np.diff(t)))
    acc_ms = np.ascontiguousarray(acc * G0)
    g = np.ascontiguousarray(gyr)
    m = np.ascontiguousarray(mag)
    rows = {}
    cal, cal_path = ecompass_calibrate(with_gyro_inline(path, gpath))
    if cal is not None:
        what = f"own calibration, model {cal.model}" + (
            f", {len(cal.segments['spans'])} segment calibrations" if getattr(cal, "segments", None) else "")
        gm = (cal.quality or {}).get("gyro_model_check")
        if gm:
            sc = ", ".join(f"{k} {v:.2f}" for k, v in gm["scatter_deg"].items())
            what += (f" (gyro ranking, azimuth scatter deg RMS: {sc}; the fit chose {gm['fit_choice']}, the gyro "
                     f"preferred {gm['preferred']} ({100 * (1 - gm['ratio']):.0f} % less scatter, lower in "
                     f"{100 * gm['share']:.0f} % of the resamples): {gm['used']} used)")
    elif sensor_cal is not None and sensor_cal[0] is not None:
        what = f"own calibration refused ({cal_path}); --cal {Path(sensor_cal[1]).name} (the same sensor)"
        cal, cal_path = sensor_cal
    else:
        what = f"own calibration refused ({cal_path}); no --cal"
        cal, cal_path = None, None
    own = (cal, cal_path)
    run, lines = ecompass_heading(path, gpath, cal, cal_path)
    rows["ecompass fused (offline VQF core)"] = score(run.q, ref, mv) + (100 * np.mean(run.mag_disturbed),)
    run_on, _ = ecompass_heading(path, gpath, cal, cal_path, mode="online")
    rows["ecompass fused (online VQF core)"] = score(run_on.q, ref, mv) + (100 * np.mean(run_on.mag_disturbed),)
    o = vqf.offlineVQF(g, acc_ms, m, ts)
    rows["offline VQF"] = score(o["quat9D"], ref, mv) + (100 * np.mean(o["magDistDetected"]),)
    on = vqf.VQF(ts).updateBatch(g, acc_ms, m)
    rows["online VQF"] = score(on["quat9D"], ref, mv) + (100 * np.mean(on["magDistDetected"]),)
    if with_imufusion:
        rows["imufusion (README defaults)"] = score(imufusion_quat(t, acc, mag, gyr), ref, mv) + (float("nan"),)
    static, _ = ecompass_heading(path, gpath, cal, cal_path, fusion="off")
    rows["per-sample tilt heading"] = score(static.q, ref, mv) + (100 * np.mean(static.mag_disturbed),)
    checks = []
    for ln in lines:
        m = re.search(r"calibration on (.+?) \(([\d.]+-[\d.]+) s\): .*scatters ([\d.]+) deg RMS with it and "
                      r"([\d.]+) deg as recorded \(.*?\): (applied|NOT applied)", ln)
        if m:
            checks.append(f"gyro check on {m[1]}: {m[5]} ({m[3]} deg with the calibration, {m[4]} deg without)")
    return rows, what, checks, own


def timing(name):
    """Best of 3, in one run: ``ecompass.fuse`` (the filter stage), ``run_heading`` (everything between the
    normalised data and the output columns: gyro conventions, the calibration's gyro check, fusion,
    disturbance flags) and ``vqf.offlineVQF`` on the same samples."""
    import vqf

    path, gpath = trial_files(name)
    cal, cal_path = ecompass_calibrate(path)
    norm, rec, cal, _ = pipeline.load_for_heading(path, cal, cal_path)
    gyro = pipeline.sidecar_gyro(rec, gpath)
    t, acc, mag, gyr, _, _ = load(name)
    ts = float(np.median(np.diff(t)))
    # Wall clock and this process's CPU time: on the shared 2 cores the CPU time is the steadier figure.
    best = {(k, c): np.inf for k in ("fuse", "run_heading", "vqf") for c in ("wall", "cpu")}
    for _ in range(5):
        for k, f in (("fuse", lambda: fuse(norm.t, norm.down, norm.mag, gyro, earth="ned")),
                     ("run_heading", lambda: heading_run.run_heading(norm, rec, cal, gyro=gyro, earth="ned")),
                     ("vqf", lambda: vqf.offlineVQF(np.ascontiguousarray(gyr), np.ascontiguousarray(acc * G0),
                                                    np.ascontiguousarray(mag), ts))):
            w0, c0 = time.perf_counter(), time.process_time()
            f()
            best[(k, "wall")] = min(best[(k, "wall")], time.perf_counter() - w0)
            best[(k, "cpu")] = min(best[(k, "cpu")], time.process_time() - c0)
    return len(t), best


def end_to_end(n=1_000_000):
    """``ecompass heading`` on n synthetic rows with a gyro column (seconds, wall clock)."""
    out = ROOT / "build" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    path = out / "fusion_1e6_v2.csv"
    if not path.exists():
        rng = np.random.default_rng(1)
        t = np.arange(n) * 0.004
        yaw = 0.5 * t
        acc = np.column_stack([np.zeros(n), np.zeros(n), np.ones(n)]) + rng.normal(0, 0.002, (n, 3))
        mag = np.column_stack([0.2 * np.sin(yaw), 0.2 * np.cos(yaw), -0.4 * np.ones(n)]) + rng.normal(0, 0.001, (n, 3))
        # Body z up: a field turning as (sin, cos) in the body is the body turning at +0.5 rad/s about z.
        gyr = np.column_stack([np.zeros(n), np.zeros(n), 0.5 * np.ones(n)]) + rng.normal(0, 0.002, (n, 3))
        np.savetxt(path, np.column_stack([t, acc, mag, gyr]), delimiter=",", fmt="%.6f",
                   header="t,ax,ay,az,mx,my,mz,gx,gy,gz", comments="")
    exe = Path(sys.executable).parent / "ecompass"
    t0 = time.perf_counter()
    subprocess.run([str(exe), "heading", str(path), "-o", str(out / "fusion_1e6_heading.csv")], check=True,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def floor(name: str, seed: int) -> list:
    """What the distorted trial's heading can reach: the true inverse of the added distortion (the oracle)
    and each model fitted with and without the alignment, on the distorted and on the recorded field.

    Every field is fused the same way (:func:`ecompass.fuse`, offline, the calibration applied throughout)
    and scored by :func:`score`. ``M A`` is the fitted matrix times the added soft iron: what the fit
    leaves of the distortion (singular values relative to their mean, and its rotation). Fits are made on
    the trial without its gyro columns: a model asked for is judged against ``none`` by the dip test,
    which the gyro's still samples (one rest orientation) make refuse.
    """
    from ecompass.apply import apply_calibration

    t, acc, rec_mag, gyr, ref, mv = load(name)
    b, a = distortion(seed)
    dist_mag = rec_mag @ a.T + b

    def scored(mag):
        r = fuse(t, -acc, mag, gyr, earth="enu", frame="z-up")
        return "{:.2f} | {:.2f}".format(*score(r.q, ref, mv)[::2])

    out = [f"| {name[:2]} | field | model (--align) | M A: singular values / mean, rotation (deg) | "
           "heading RMSE (deg) | offset removed (deg) |", "|---|---|---|---|---|---|",
           f"| {name[:2]} | recorded | (as recorded) | | {scored(rec_mag)} |",
           f"| {name[:2]} | distorted | (as distorted, no calibration) | | {scored(dist_mag)} |",
           f"| {name[:2]} | distorted | oracle: the added distortion's true inverse | | "
           f"{scored((dist_mag - b) @ np.linalg.inv(a).T)} |"]
    for form, seed_or_none, added in (("recorded", None, np.eye(3)), ("distorted", seed, a)):
        norm, _ = pipeline.load_for_calibration(trial_files(name, seed_or_none)[0])
        for model in ("auto", "offset", "diagonal", "full"):
            for align in ("off", "on"):
                try:
                    c = pipeline.calibrate(norm, model=model, align=align).calibration
                except CalibrationRefused as e:
                    out.append(f"| {name[:2]} | {form} | {model} ({align}) | refused: {e.summary} | | |")
                    continue
                u, sv, vt = np.linalg.svd(np.asarray(c.matrix) @ added)
                rot = np.degrees(np.arccos(np.clip((np.trace(u @ vt) - 1) / 2, -1, 1)))
                out.append(f"| {name[:2]} | {form} | {model}{' -> ' + c.model if model == 'auto' else ''} ({align}) | "
                           f"{', '.join(f'{x:.3f}' for x in sv / sv.mean())}; {rot:.2f} | "
                           f"{scored(apply_calibration(norm.mag, c.offset, c.matrix))} |")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=7, help="seed of the added hard and soft iron (one sensor: the "
                                                        "same distortion for every trial)")
    ap.add_argument("--no-imufusion", action="store_true", help="skip imufusion (slow Python loop)")
    ap.add_argument("--no-e2e", action="store_true", help="skip the 10^6-row end-to-end run")
    ap.add_argument("--floor", action="store_true", help="also: the distorted trial 01 against the true inverse of "
                                                        "its distortion and every model fitted (what a fit can reach)")
    args = ap.parse_args(argv)
    lines = ["| trial | magnetometer | method | heading RMSE (deg) | heading RMSE, offset removed (deg) | "
             "total RMSE (deg) | flagged disturbed % |",
             "|---|---|---|---|---|---|---|"]
    summary = {}
    calib_lines = []
    sensor = {}
    for name in TRIALS:
        for form, seed in (("as recorded", None), ("distorted", args.seed)):
            rows, what, checks, own = run_trial(name, seed, not args.no_imufusion, sensor.get(form))
            sensor.setdefault(form, own)       # the first trial (01, full coverage) calibrates the sensor
            for method, (h, h0, tot, dist) in ((k, (v[0], v[2], v[1], v[3])) for k, v in rows.items()):
                lines.append(f"| {name[:2]} | {form} | {method} | {h:.2f} | {h0:.2f} | {tot:.2f} | "
                             f"{'' if not np.isfinite(dist) else f'{dist:.1f}'} |")
                summary[(name, form, method)] = h
            print(f"{name} {form}: done ({what})", file=sys.stderr)
            calib_lines.append(f"- {name[:2]} {form}: {what}" + "".join("; " + c for c in checks))
    lines.append("")
    lines += calib_lines
    lines.append("")
    lines.append("| trial | ecompass / offline VQF (as recorded) | ecompass distorted / as recorded |")
    lines.append("|---|---|---|")
    for name in TRIALS:
        e = summary[(name, "as recorded", "ecompass fused (offline VQF core)")]
        v = summary[(name, "as recorded", "offline VQF")]
        d = summary[(name, "distorted", "ecompass fused (offline VQF core)")]
        lines.append(f"| {name[:2]} | {e / v:.2f} | {d / e:.2f} |")
    lines.append("")
    n, best = timing(TRIALS[0])
    for c in ("wall", "cpu"):
        v = best[("vqf", c)]
        lines.append(f"time ({c}, best of 5, one run) on {n} samples: vqf.offlineVQF {1000 * v:.1f} ms; ecompass.fuse "
                     f"{1000 * best[('fuse', c)]:.1f} ms ({best[('fuse', c)] / v:.2f}x); run_heading with the "
                     f"calibration (gyro conventions + gyro check + fuse + flags) "
                     f"{1000 * best[('run_heading', c)]:.1f} ms ({best[('run_heading', c)] / v:.2f}x)")
    if args.floor:
        lines.append("")
        lines += floor(TRIALS[0], args.seed)
    print("\n".join(lines), flush=True)
    if not args.no_e2e:
        lines.append(f"ecompass heading end to end, 10^6 rows with a gyro column (CSV in, CSV out): "
                     f"{end_to_end():.1f} s")
        print(lines[-1])
    text = "\n".join(lines) + "\n"
    out = ROOT / "build" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    (out / "fusion.md").write_text(text)


if __name__ == "__main__":
    main()
