"""Explicit conventions: accelerometer sign, magnetometer units, axis maps, body frame.

Every convention ecompass uses is a value of one of the types here. They are
recorded in the calibration file and printed in reports; where ecompass
detects one from the data, the detector returns what it decided *and why*,
so the caller can print it together with the option that overrides it.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from enum import Enum

import numpy as np

from .errors import UserError
from .median import median
from .rows import RowSizes, row_finite, row_norm


class AccelConvention(str, Enum):
    """Sign of the accelerometer reading at rest.

    ``GRAVITY``: a level sensor reads +1 g on its *downward* axis (the
    application note, MATLAB ``ecompass``, ``ahrs``).
    ``SPECIFIC_FORCE``: +1 g on its *upward* axis (what real accelerometers,
    PX4, ArduPilot and ROS output).
    """

    GRAVITY = "gravity"
    SPECIFIC_FORCE = "specific-force"


class MagUnits(str, Enum):
    """Magnetometer units. Internally everything is Gauss."""

    GAUSS = "gauss"
    UT = "ut"
    NT = "nt"
    MG = "mgauss"
    TESLA = "tesla"


#: Multiply a reading in these units by this to get Gauss.
TO_GAUSS = {
    MagUnits.GAUSS: 1.0,
    MagUnits.UT: 0.01,
    MagUnits.NT: 1e-5,
    MagUnits.MG: 1e-3,
    MagUnits.TESLA: 1e4,
}


class AccelUnits(str, Enum):
    """Accelerometer units. Internally everything is g."""

    G = "g"
    MPS2 = "m/s2"


STANDARD_GRAVITY = 9.80665  # m/s^2 per g

#: Body frame, used only to define roll and pitch (heading needs no frame).
class Frame(str, Enum):
    """Which way the body z axis points when the vehicle is level.

    ``Z_DOWN``: x forward, y right, z down (FRD / NED aerospace).
    ``Z_UP``: x forward, y left, z up (FLU / ENU, ROS REP-103).
    """

    Z_DOWN = "z-down"
    Z_UP = "z-up"


# ---------------------------------------------------------------- scales


def parse_scale(value, what: str = "--mag-scale") -> float:
    """A counts-per-unit scale: a positive, finite number (booleans are not numbers).

    Parameters
    ----------
    value : float or str
        Counts per unit, for example ``16384`` for an int16 accelerometer at +-2 g.
    what : str
        Option or field named in the error message.
    """
    try:
        if isinstance(value, bool):
            raise ValueError
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not (np.isfinite(v) and 0 < v < 1e12):
        raise UserError(f"{what} {value!r}: give the counts per unit as a positive number "
                        "(for example 16384 counts per g, or 6.67 counts per uT)")
    return v


# ---------------------------------------------------------------- axis maps


def parse_axes(spec: str, what: str = "--axes") -> np.ndarray:
    """Parse an axis map such as ``"y,x,-z"`` into a signed permutation matrix.

    Parameters
    ----------
    spec : str
        Three comma-separated entries; entry *i* says which file column
        (``x``, ``y`` or ``z``, optionally signed) becomes body axis *i*.
        ``"y,x,-z"``: body x = file y, body y = file x, body z = -file z.
    what : str
        Option name used in the error message.

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        Matrix ``P`` with ``body = P @ file``.
    """
    if not isinstance(spec, str):
        raise UserError(f"{what} {spec!r}: give the axis map as a string, for example \"y,x,-z\"")
    parts = [p.strip().lower() for p in spec.split(",")]
    if len(parts) != 3:
        raise UserError(f"{what} {spec!r}: give three comma-separated axes, for example y,x,-z")
    p = np.zeros((3, 3))
    used = set()
    for i, part in enumerate(parts):
        if not part:
            raise UserError(f"{what} {spec!r}: entry {i + 1} of 3 is empty; give three axes, for example y,x,-z")
        sign = 1.0
        # ("" in "+-" is True in Python: test the first character only when there is one.)
        if part[0] in "+-":
            sign = -1.0 if part[0] == "-" else 1.0
            part = part[1:]
        if part not in ("x", "y", "z") or part in used:
            raise UserError(
                f"{what} {spec!r}: each of x, y, z must appear once, optionally with a sign, for example y,x,-z")
        used.add(part)
        p[i, "xyz".index(part)] = sign
    return p


#: ``--forward AXIS``: the proper rotation (an axis map, ``body = F @ board``) that makes the board's
#: ``AXIS`` the body x whose heading is given; the other axes follow by a turn about the third.
FORWARD_MAPS = {"x": "x,y,z", "-x": "-x,-y,z", "y": "y,-x,z", "-y": "-y,x,z", "z": "z,y,-x", "-z": "-z,y,x"}


def forward_map(axis: str, what: str = "--forward") -> np.ndarray:
    """``F`` of ``--forward AXIS`` (see :data:`FORWARD_MAPS`): ``body = F @ board`` axes.

    Parameters
    ----------
    axis : {"x", "-x", "y", "-y", "z", "-z"}
        The board's axis that points forward (the one whose heading is wanted).
    what : str
        Option name for the error message.
    """
    key = str(axis).strip().lower().removeprefix("+")
    if key not in FORWARD_MAPS:
        raise UserError(f"{what} {axis!r}: give the board axis that points forward: one of "
                        f"{'|'.join(FORWARD_MAPS)}")
    return parse_axes(FORWARD_MAPS[key], what)


def board_axes(spec: str, forward: str) -> str:
    """The axis map before ``--forward``: ``F^T P`` of an effective map ``P`` (the recorded one)."""
    return format_axes(forward_map(forward).T @ parse_axes(spec))


def format_axes(p: np.ndarray) -> str:
    """Inverse of :func:`parse_axes`: a signed permutation matrix as ``"y,x,-z"``."""
    p = np.asarray(p)
    out = []
    for row in p:
        j = int(np.argmax(np.abs(row)))
        out.append(("-" if row[j] < 0 else "") + "xyz"[j])
    return ",".join(out)


def signed_permutations() -> list[np.ndarray]:
    """All 48 signed 3x3 permutation matrices (24 proper rotations and 24 reflections)."""
    import itertools

    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            p = np.zeros((3, 3))
            for i, j in enumerate(perm):
                p[i, j] = signs[i]
            mats.append(p)
    return mats


# ---------------------------------------------------------------- detection


@dataclass
class Detection:
    """A convention decided from the data, with the reason and the override."""

    value: str
    reason: str
    override: str

    def message(self, name: str) -> str:
        return f"{name}: detected {self.value} ({self.reason}); override with {self.override}"


def detect_mag_units(mag: np.ndarray, sizes=None) -> Detection:
    """Decide the magnetometer units from the median field magnitude.

    The Earth's field is 0.25-0.65 G = 25-65 uT = 25 000-65 000 nT
    = 2.5e-5-6.5e-5 T; hard iron can add a few times that, so the decision
    uses wide bands. Milligauss (250-650) is not told from uT by magnitude
    and must be given.

    Parameters
    ----------
    mag : numpy.ndarray, shape (N, 3)
        Raw magnetometer readings in unknown units.
    sizes : ecompass.rows.RowSizes, optional
        Their row norms, when the caller has them (the same result, from those).
    """
    sizes = RowSizes.of(mag, sizes)
    if sizes.finite(nonzero=True).size == 0:
        raise UserError("magnetometer: no finite, non-zero samples to decide the units from; pass --mag-units")
    med = sizes.median(nonzero=True)
    if med < 1e-3:
        unit = MagUnits.TESLA      # ROS sensor_msgs/MagneticField
    elif med < 8.0:
        unit = MagUnits.GAUSS
    elif med < 8000.0:
        unit = MagUnits.UT
    else:
        unit = MagUnits.NT
    return Detection(unit.value, f"median |m| = {med:.4g}", "--mag-units gauss|ut|nt|mgauss|tesla")


def detect_accel_units(accel: np.ndarray, sizes=None) -> Detection:
    """Decide between g and m/s^2 from the median magnitude (1 against 9.81).

    Parameters
    ----------
    accel : numpy.ndarray, shape (N, 3)
        Accelerometer readings in unknown units.
    sizes : ecompass.rows.RowSizes, optional
        Their row norms, when the caller has them (the same result, from those).
    """
    sizes = RowSizes.of(accel, sizes)
    if sizes.finite().size == 0:
        raise UserError("accelerometer: no finite samples")
    med = sizes.median()
    unit = AccelUnits.MPS2 if med > 3.0 else AccelUnits.G
    return Detection(unit.value, f"median |a| = {med:.4g}", "--accel-units g|m/s2")


def dip_angle_deg(down: np.ndarray, mag: np.ndarray) -> np.ndarray:
    """Angle between the down direction and the field below the horizontal, degrees.

    Positive when the field points below the horizon (northern hemisphere).
    """
    down = np.asarray(down, float)
    mag = np.asarray(mag, float)
    c = np.einsum("ij,ij->i", down, mag) / (row_norm(down) * row_norm(mag))
    return np.degrees(np.arcsin(np.clip(c, -1.0, 1.0)))


def detect_accel_convention(accel: np.ndarray, mag: np.ndarray,
                            inclination_deg: float | None = None) -> Detection:
    """Decide the accelerometer sign from the dip angle.

    Taking the accelerometer as *gravity* (down), the field must dip below the
    horizon in the northern hemisphere. With a known inclination (from a
    location and the World Magnetic Model) its sign is used instead of the
    northern-hemisphere assumption.

    Parameters
    ----------
    accel : numpy.ndarray, shape (N, 3)
        Accelerometer, any units, body axes.
    mag : numpy.ndarray, shape (N, 3)
        Magnetometer, any units, body axes.  Hard iron biases the dip, but a
        field dipping by more than a few degrees still gives the right sign.
    inclination_deg : float, optional
        Expected inclination at the site, degrees, positive down.
    """
    ok = row_finite(accel) & row_finite(mag)
    ok &= (row_norm(accel) > 0) & (row_norm(mag) > 0)
    if not ok.any():
        raise UserError("cannot decide the accelerometer sign: no finite samples; pass --accel-convention")
    dip = median(dip_angle_deg(np.asarray(accel)[ok], np.asarray(mag)[ok]), overwrite=True)
    expect_down = True if inclination_deg is None else inclination_deg >= 0
    where = ("northern hemisphere assumed (in the southern give --location or --inclination)" if inclination_deg is None
             else f"expected inclination {inclination_deg:+.1f} deg")
    conv = AccelConvention.GRAVITY if (dip > 0) == expect_down else AccelConvention.SPECIFIC_FORCE
    return Detection(conv.value,
                     f"dip angle {dip:+.1f} deg taking the accelerometer as gravity, {where}",
                     "--accel-convention gravity|specific-force")


# ---------------------------------------------------------------- the set


@dataclass
class Conventions:
    """The complete set of conventions for one data source.

    Attributes
    ----------
    accel_convention : str
        ``"gravity"`` or ``"specific-force"``.
    mag_units : str
        Units of the file's magnetometer columns (``gauss``, ``ut``, ``nt``,
        ``mgauss``, ``tesla``).
    accel_units : str
        ``"g"`` or ``"m/s2"``.
    accel_axes, mag_axes : str
        Axis maps from file columns to body axes (see :func:`parse_axes`),
        ``--forward`` included.
    forward : str
        The board axis that is body x (``--forward``, :data:`FORWARD_MAPS`);
        already composed into both axis maps, recorded to say so.
    frame : str
        ``"z-down"`` or ``"z-up"``; only roll and pitch depend on it.
    accel_scale, mag_scale : float
        Counts per unit (per ``accel_units``, per ``mag_units``): a file value
        is divided by it before the unit conversion (1 = the file holds units).
    """

    accel_convention: str = AccelConvention.SPECIFIC_FORCE.value
    mag_units: str = MagUnits.GAUSS.value
    accel_units: str = AccelUnits.G.value
    accel_axes: str = "x,y,z"
    mag_axes: str = "x,y,z"
    frame: str = Frame.Z_DOWN.value
    accel_scale: float = 1.0
    mag_scale: float = 1.0
    forward: str = "x"
    detected: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("detected")
        if d["forward"] == "x":          # the default: files stay as before (older readers load them)
            d.pop("forward")
        return d

    def describe(self) -> list[str]:
        """Human-readable lines, one per convention, marking detected ones."""
        out = []
        for k, v in self.to_dict().items():
            how = " (detected: " + self.detected[k] + ")" if k in self.detected else ""
            out.append(f"{k.replace('_', '-')}: {v}{how}")
        return out
