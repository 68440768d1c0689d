"""ROS1 and ROS2 bags via ``rosbags``: ``.bag``, a rosbag2 folder, ``.db3`` or ``.mcap``.

ROS conventions (REP-103, REP-145): body FLU (x forward, y left, z up),
``sensor_msgs/Imu.linear_acceleration`` as specific force in m/s^2 (a level
sensor reads +9.81 on z), ``angular_velocity`` in rad/s and
``sensor_msgs/MagneticField.magnetic_field`` in Tesla, all in the
message's ``header.frame_id``. Time is ``header.stamp`` (the sensor's
time), falling back to the bag's receive time where the stamp is zero.

The reader takes one ``sensor_msgs/Imu`` topic and one
``sensor_msgs/MagneticField`` topic: automatically when the bag has one of
each, otherwise the ones named by ``imu_topic`` and ``mag_topic``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import UserError
from .align import align, to_recording

CONVENTIONS = {"accel_convention": "specific-force", "accel_units": "m/s2", "mag_units": "tesla",
               "frame": "z-up", "accel_axes": "x,y,z", "mag_axes": "x,y,z"}
IMU_TYPE = "sensor_msgs/msg/Imu"
MAG_TYPE = "sensor_msgs/msg/MagneticField"


def _norm_type(t: str) -> str:
    """``sensor_msgs/Imu`` (ROS1 spelling) -> ``sensor_msgs/msg/Imu``."""
    parts = t.split("/")
    return f"{parts[0]}/msg/{parts[-1]}" if len(parts) == 2 else t


def _first_line(e: BaseException) -> str:
    s = str(e).strip()
    return s.splitlines()[0] if s else type(e).__name__


def _pick(path: str, conns, msgtype: str, wanted: str | None, option: str):
    """The one connection of ``msgtype`` (or the one named ``wanted``)."""
    of_type = [c for c in conns if _norm_type(c.msgtype) == msgtype]
    topics = sorted({c.topic for c in of_type})
    if wanted is not None:
        w = wanted if wanted.startswith("/") else "/" + wanted
        chosen = [c for c in of_type if c.topic in (wanted, w)]
        if not chosen:
            other = sorted({c.topic for c in conns if c.topic in (wanted, w)})
            if other:
                raise UserError(f"{path}: {option} {wanted}: that topic is not {msgtype.replace('/msg/', '/')}")
            raise UserError(f"{path}: {option} {wanted}: no such topic (topics of type "
                            f"{msgtype.replace('/msg/', '/')}: {', '.join(topics) or 'none'})")
        return chosen
    if not of_type:
        listing = ", ".join(sorted({f"{c.topic} ({_norm_type(c.msgtype).replace('/msg/', '/')})" for c in conns}))
        raise UserError(f"{path}: no {msgtype.replace('/msg/', '/')} topic in the bag "
                        f"(topics: {listing or 'none'})")
    if len(topics) > 1:
        raise UserError(f"{path}: several {msgtype.replace('/msg/', '/')} topics ({', '.join(topics)}); "
                        f"choose one with {option}")
    return of_type


def _stamp(msg, bag_ns: int) -> float:
    st = msg.header.stamp
    s = int(st.sec) + int(st.nanosec) * 1e-9
    return s if s > 0 else bag_ns * 1e-9


def _collect(path, messages, deserialize, imu_conns, mag_conns):
    """Timestamps and vectors of the chosen topics."""
    imu_topics = {c.topic for c in imu_conns}
    t_imu, acc, gyr, t_mag, mag = [], [], [], [], []
    frames = {"imu": set(), "mag": set()}
    no_gyro = 0
    no_accel = 0
    for conn, bag_ns, raw in messages:
        msg = deserialize(raw, conn.msgtype)
        if conn.topic in imu_topics:
            t_imu.append(_stamp(msg, bag_ns))
            la, av = msg.linear_acceleration, msg.angular_velocity
            # A covariance of -1 in its first element means "this field is not provided" (sensor_msgs/Imu).
            if msg.linear_acceleration_covariance[0] == -1:
                no_accel += 1
                acc.append((np.nan, np.nan, np.nan))
            else:
                acc.append((la.x, la.y, la.z))
            if msg.angular_velocity_covariance[0] == -1:
                no_gyro += 1
                gyr.append((np.nan, np.nan, np.nan))
            else:
                gyr.append((av.x, av.y, av.z))
            frames["imu"].add(msg.header.frame_id)
        else:
            t_mag.append(_stamp(msg, bag_ns))
            f = msg.magnetic_field
            mag.append((f.x, f.y, f.z))
            frames["mag"].add(msg.header.frame_id)
    return (np.asarray(t_imu, float), np.asarray(acc, float).reshape(-1, 3), np.asarray(gyr, float).reshape(-1, 3),
            np.asarray(t_mag, float), np.asarray(mag, float).reshape(-1, 3), frames, no_gyro, no_accel)


def _bare_mcap(path: str):
    """Open a lone ``.mcap`` file (no ``metadata.yaml`` beside it)."""
    from rosbags.rosbag2.storage_mcap import McapReader
    from rosbags.typesys import Stores, get_typestore

    reader = McapReader(Path(path))
    reader.open()
    store = get_typestore(Stores.LATEST)
    return reader, reader.connections, (lambda raw, typ: store.deserialize_cdr(raw, _norm_type(typ)))


def _target(path: str):
    """What to open for ``path``: the file or its rosbag2 folder, whether it is a lone MCAP file, and its kind."""
    p = Path(path)
    target = p
    if p.is_file() and p.suffix.lower() in (".db3", ".mcap") and (p.parent / "metadata.yaml").exists():
        target = p.parent          # a storage file inside a rosbag2 folder: open the folder
    bare = p.is_file() and p.suffix.lower() == ".mcap" and target is p
    if p.is_file() and p.suffix.lower() == ".db3" and target is p:
        raise UserError(f"{path}: a .db3 file needs the metadata.yaml of its rosbag2 folder beside it; "
                        "give the folder")
    kind = "ROS2 MCAP file" if bare else ("ROS1 bag" if target.suffix.lower() == ".bag" else "rosbag2 recording")
    if target.is_file() and target.suffix.lower() == ".bag":
        with open(target, "rb") as f:
            if not f.read(13).startswith(b"#ROSBAG V2.0"):
                raise UserError(f"{path}: not a ROS1 bag: it does not start with '#ROSBAG V2.0'")
    return target, bare, kind


def _open(path: str, target: Path, bare: bool):
    """An opened reader, its connections and a ``deserialize(raw, msgtype)``."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if bare:
        return _bare_mcap(path)
    reader = AnyReader([target], default_typestore=get_typestore(Stores.LATEST))
    try:
        reader.open()
    except Exception:
        try:
            reader.close()
        except Exception:
            pass
        raise
    return reader, reader.connections, reader.deserialize


def open_bag(path: str):
    """Open a bag as :func:`read_rosbag` does: ``(reader, connections, deserialize)``; close the reader after.

    Raises :class:`~ecompass.errors.UserError` for a missing ``rosbags`` or a file
    that is not a bag; rosbags' own errors on a damaged file pass through.
    """
    try:
        import rosbags.highlevel  # noqa: F401
    except ImportError:
        raise UserError(f"{path}: reading ROS bags needs rosbags; pip install 'ecompass[ros]'") from None
    target, bare, _ = _target(path)
    return _open(path, target, bare)


def read_rosbag(path: str, imu_topic: str | None = None, mag_topic: str | None = None, **_ignored):
    """Read a ROS1 bag, a rosbag2 folder (sqlite3 or mcap) or a lone ``.mcap`` file.

    Parameters
    ----------
    path : str
        ``.bag`` file, rosbag2 folder (with ``metadata.yaml``), a ``.db3`` or
        ``.mcap`` file.
    imu_topic : str, optional
        Topic of ``sensor_msgs/Imu`` (needed when there are several).
    mag_topic : str, optional
        Topic of ``sensor_msgs/MagneticField`` (needed when there are several).

    Returns
    -------
    Recording
        One row per valid magnetometer message; accelerometer in m/s^2,
        magnetometer in Tesla, gyro in rad/s, frame FLU (z up).
    """
    try:
        import rosbags.highlevel  # noqa: F401
    except ImportError:
        raise UserError(f"{path}: reading ROS bags needs rosbags; pip install 'ecompass[ros]'") from None
    target, bare, kind = _target(path)
    reader = None
    try:
        reader, conns, deserialize = _open(path, target, bare)
        imu_c = _pick(path, conns, IMU_TYPE, imu_topic, "--imu-topic")
        mag_c = _pick(path, conns, MAG_TYPE, mag_topic, "--mag-topic")
        try:
            msgs = reader.messages(connections=imu_c + mag_c)
            t_imu, acc, gyr, t_mag, mag, frames, no_gyro, no_accel = _collect(path, msgs, deserialize, imu_c, mag_c)
        except UserError:
            raise
        except Exception as e:  # truncated chunks, bad records, decompression errors
            raise UserError(f"{path}: cannot read the {kind} ({_first_line(e)}); the file is truncated or corrupt") \
                from None
    except UserError:
        raise
    except Exception as e:  # rosbags raises its own error types and OSError/struct errors on bad files
        hint = ""
        if kind == "ROS1 bag" and "index" in str(e).lower():
            hint = "; a bag cut short has no index: repair it with 'rosbag reindex'"
        raise UserError(f"{path}: not a readable {kind} ({_first_line(e)}){hint}") from None
    finally:
        if reader is not None:
            try:
                reader.close()
            except Exception:
                pass
    if t_mag.size == 0 or t_imu.size == 0:
        raise UserError(f"{path}: the bag has no messages on {imu_c[0].topic} or {mag_c[0].topic} "
                        "(truncated recording?)")
    gyro = None if no_gyro == len(t_imu) else gyr
    notes = [f"accelerometer{' and gyro' if gyro is not None else ''}: {imu_c[0].topic} "
             f"(sensor_msgs/Imu, frame {', '.join(sorted(frames['imu'])) or '?'})",
             f"magnetometer: {mag_c[0].topic} (sensor_msgs/MagneticField, frame "
             f"{', '.join(sorted(frames['mag'])) or '?'}), Tesla",
             "time: header.stamp"]
    if frames["imu"] and frames["mag"] and frames["imu"] != frames["mag"]:
        notes.append(f"the Imu and MagneticField frames differ ({', '.join(sorted(frames['imu']))} against "
                     f"{', '.join(sorted(frames['mag']))}); ecompass takes them as the same axes, "
                     "pass --mag-axes if they are not")
    if no_accel:
        notes.append(f"{no_accel} Imu messages mark linear_acceleration as not provided (covariance -1)")
    al = align(t_mag, mag, t_imu, acc, gyro)
    info = {"format_detail": kind, "topics": {"accel": imu_c[0].topic, "mag": mag_c[0].topic},
            "messages": {"imu": int(t_imu.size), "mag": int(t_mag.size)}, "notes": notes}
    return to_recording(path, "rosbag", al, CONVENTIONS, info)
