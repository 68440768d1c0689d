"""The improved 2-D model (level turns): circle or ellipse in the level frame,
with the z offset from the priors (inclination or field) or the tilts."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..rows import take_rows
from . import choice, select
from .geometric import Priors, Problem, Spec, pack, refine, unpack
from .planar import conic_fit_2d, level_rotation
from .uncertainty import z_offset_sensitivity

#: Heading error (degrees at 30 deg tilt) per standard deviation of the z offset above
#: which the tilts are said not to determine it.
Z_DETERMINED_DEG = 1.0


def _fit_2d(down, mag, qs, prob: Problem, priors: Priors, log: list, rows, choices: list | None = None):
    """The improved 2-D model; returns ``(fit, info)``; the ellipse-or-circle decision goes to ``choices``."""
    dq = take_rows(down, qs) if np.count_nonzero(qs) >= 10 else down
    u = level_rotation(dq[::max(1, len(dq) // 20000)])
    ml = prob.mag @ u.T
    sel = prob.use_dip if np.count_nonzero(prob.use_dip) >= 10 else np.ones(len(ml), bool)
    info = {"level_rotation": u}
    fits = {}
    for soft in (False, True):
        init = conic_fit_2d(ml[sel, 0], ml[sel, 1], ellipse=soft)
        if init is None:
            continue
        ctr, s2 = init
        rh = 1.0 / np.sqrt(abs(np.linalg.det(s2)))          # horizontal radius, Gauss
        mz = float(np.median(ml[sel, 2]))
        bz0 = _z_offset_from_priors(priors, rh, mz)
        bz_held = bz0 if bz0 is not None else 0.0
        v = mz - bz_held
        fr = np.hypot(rh, v)
        b_level = np.array([ctr[0], ctr[1], bz_held])
        m_level = np.zeros((3, 3))
        m_level[:2, :2] = s2 * rh / fr
        m_level[2, 2] = 1.0 / fr
        b0, m0 = u.T @ b_level, u.T @ m_level @ u
        # First with the z offset held (always well posed), then freed.
        spec_h = Spec("2d", level=u, soft2d=soft, bz=bz_held)
        try:
            fh = refine(prob, spec_h, pack(b0, m0, v / fr, spec_h), priors)
        except (ValueError, np.linalg.LinAlgError):
            continue
        spec = Spec("2d", level=u, soft2d=soft, bz=None)
        pz = replace(priors, z_offset_g=bz_held)
        pb, pm, pmu = unpack(fh.p, spec_h)
        try:
            f = refine(prob, spec, pack(pb, pm, pmu, spec), pz)
            sd = float(np.sqrt(max(f.cov[2, 2], 0.0)))
            zerr = z_offset_sensitivity(f.p, spec, 30.0, sd)
        except (ValueError, np.linalg.LinAlgError):
            f, sd, zerr = None, float("inf"), float("inf")
        if f is None or not np.isfinite(zerr) or zerr > Z_DETERMINED_DEG:
            f = fh
            f.extra["z_offset"] = "prior" if bz0 is not None else "unobserved"
        else:
            f.extra["z_offset"] = "prior" if bz0 is not None else "tilts"
        f.extra["z_sigma_g"] = sd
        fits["ellipse" if soft else "circle"] = f
    if not fits:
        return None, info
    if len(fits) == 2:
        s1 = min(f.sigma1 for f in fits.values())
        s2 = min(f.sigma2 for f in fits.values())
        h0 = select.held_out(prob, fits["circle"], s1, s2, priors)
        h1 = select.held_out(prob, fits["ellipse"], s1, s2, priors)
        _, t, gain = select.better(h0.total, h1.total)
        ok, share = choice.pair(h0.total, h1.total)
        log.append(f"2d ellipse against circle: held-out loss {100 * gain:+.1f} % (t = {t:.1f}), better in "
                   f"{100 * share:.0f} % of {choice.RESAMPLES} block-bootstrap resamples: "
                   + ("ellipse kept" if ok else "circle kept (the ellipse is not better beyond noise, needs "
                      f"{100 * choice.KEEP_SHARE:.0f} %)"))
        chosen = fits["ellipse"] if ok else fits["circle"]
        if choices is not None:
            choices.append(choice.Choice("2d shape", "ellipse" if ok else "circle", share if ok else 1.0 - share,
                                         fits["circle"] if ok else fits["ellipse"], "circle" if ok else "ellipse"))
    else:
        chosen = next(iter(fits.values()))
    return chosen, info


def _z_offset_from_priors(priors: Priors, rh: float, mz: float):
    """Level-frame z offset (Gauss) implied by a known inclination or field, or ``None``.

    With the inclination, the vertical field is ``H tan(I)``; with only the
    field strength ``F`` (and the raw readings in correct Gauss) it is
    ``sqrt(F^2 - H^2)``, with the sign of the raw vertical reading.
    """
    if priors.inclination_deg is not None:
        v = rh * np.tan(np.radians(priors.inclination_deg))
        return mz - v
    if priors.field_g and priors.field_g > rh:
        v = np.sqrt(priors.field_g ** 2 - rh ** 2) * (1.0 if mz >= 0 else -1.0)
        return mz - v
    return None
