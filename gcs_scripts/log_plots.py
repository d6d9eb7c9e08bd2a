"""Figures of one flight log: the backend of `slidequad-gcs plot LOG`.

LOG is a vehicle `truth.csv` (truth and estimate side by side, one row per sample), a MAVLink
telemetry log `.tlog` (what a ground station recorded: only what the vehicle reports, so there is
no truth, only the "vehicle estimate"), or an onboard log as `slidequad-gcs logs download` fetches
it: a PX4 ULog `.ulg` (read with pyulog) or an ArduPilot DataFlash `.bin` (pymavlink's DFReader),
the vehicle's estimate again. Everything comes from the file: nothing here imports the emulator.
The figures need the `plot` extra (matplotlib, and pyulog for a ULog), imported only when used.

`load_log` returns a flat dict of 1-D numpy arrays in SI units (metres, radians, rad/s, seconds).
Each group of signals has its own time base, because a tlog's messages arrive at their own rates:

    position_time_s   est_north_m est_east_m est_down_m est_vn_mps est_ve_mps est_vd_mps
    attitude_time_s   est_roll_rad est_pitch_rad est_yaw_rad
    actuator_time_s   rotor1_radps .. rotor4_radps arm_x_m arm_y_m (a tlog: NAMED_VALUE_FLOAT W1-W4,
                      ARM_DX, ARM_DY where the vehicle sends them, else ACTUATOR_OUTPUT_STATUS)
    heartbeat_time_s  armed (0/1)
    setpoint_time_s   sp_north_m sp_east_m sp_down_m (NaN where the vehicle has no setpoint)

A truth.csv is read by the names in its header, whatever their order: it must have the columns of
`TRUTH_CSV_NEEDS`, and every column it has is returned under its own name (true_*, arm_*_cmd_m,
...: the list is the vehicle's, see docs/flight_logs.md), with `time_s` (= time_us / 1e6, the
vehicle's time since boot); all the group time keys are that same array. For a tlog the times are
seconds since the log's first packet (of any system), taken from the logger's per-packet
timestamps, and every key is present even when its message never came (empty arrays). For an
onboard log the times are the vehicle's seconds since boot, and every key is present too:

    ULog       vehicle_local_position, vehicle_attitude (q), vehicle_local_position_setpoint,
               vehicle_status (armed), and this airframe's slidequad_actuator_command and
               slidequad_arm_state (rotor speeds, arm displacements measured and commanded)
    DataFlash  XKF1 (NED position, velocity), ATT (degrees), EV (armed 10 / disarmed 11), SQR and
               SQA (rotor speeds, arm displacements); no setpoint
"""

from __future__ import annotations

import csv
import importlib
import math
import os
import warnings
from pathlib import Path

import numpy as np

PLOT_EXTRA_HINT = "install the plot extra: pip install 'slidequad[plot]'"

TIME_KEYS = ("position_time_s", "attitude_time_s", "actuator_time_s", "heartbeat_time_s", "setpoint_time_s")
POSITION_KEYS = ("est_north_m", "est_east_m", "est_down_m", "est_vn_mps", "est_ve_mps", "est_vd_mps")
ATTITUDE_KEYS = ("est_roll_rad", "est_pitch_rad", "est_yaw_rad")
ACTUATOR_KEYS = ("rotor1_radps", "rotor2_radps", "rotor3_radps", "rotor4_radps", "arm_x_m", "arm_y_m")
NAMED_ACTUATOR_NAMES = ("W1", "W2", "W3", "W4", "ARM_DX", "ARM_DY")  # NAMED_VALUE_FLOAT names of ACTUATOR_KEYS
SETPOINT_KEYS = ("sp_north_m", "sp_east_m", "sp_down_m")
# What a truth.csv must have, found by the names in its header: the vehicle writes the file and owns
# its columns (their order, and any more it adds: all are loaded, under their own names). These are
# the time, every signal `load_log` returns for any log, and the truth next to each estimate.
TRUTH_CSV_NEEDS = ("time_us", "armed", *POSITION_KEYS, *ATTITUDE_KEYS,
                   *(f"true_{key.removeprefix('est_')}" for key in POSITION_KEYS + ATTITUDE_KEYS),
                   *SETPOINT_KEYS, *ACTUATOR_KEYS)

ULOG_MAGIC = b"ULog\x01\x12\x35"
DATAFLASH_FMT_HEAD = b"\xa3\x95\x80"  # a DataFlash log opens with its FMT messages (type 128)
PX4_ARMING_STATE_ARMED = 2
ARDUPILOT_EV_ARMED, ARDUPILOT_EV_DISARMED = 10, 11

# MAVLink constants used here (common.xml), so this module needs no dialect at import time
_MAV_MODE_FLAG_SAFETY_ARMED = 128
_MAV_AUTOPILOT_INVALID = 8
_NOT_AUTOPILOT_TYPES = {6, 18, 26, 27, 30, 31}  # GCS, onboard controller, gimbal, ADSB, camera, charging station
_MAV_FRAME_LOCAL_NED = 1
_POSITION_IGNORE_BITS = 0b111  # POSITION_TARGET_TYPEMASK_X/Y/Z_IGNORE


# ---------------------------------------------------------------------------------------------- loading
def load_log(path, sysid: int | None = None) -> dict[str, np.ndarray]:
    """The log's signals as arrays (see the module docstring for the keys).

    `sysid` picks the vehicle in a tlog that holds several (default: the first autopilot seen);
    it is ignored for a truth.csv. Raises ValueError for an empty, unreadable or incomplete log.
    """
    return _load(Path(path), sysid)[0]


def _load(path: Path, sysid: int | None) -> tuple[dict[str, np.ndarray], str]:
    """(arrays, a description of the source for figure titles)."""
    kind = _log_kind(path)
    if kind == "csv":
        return _load_truth_csv(path), f"{path.name} (truth vs estimate)"
    if kind == "ulog":
        return _load_ulog(path), f"{path.name} (PX4 ULog)"
    if kind == "dataflash":
        return _load_dataflash(path), f"{path.name} (ArduPilot DataFlash)"
    data, chosen, seen = _load_tlog(path, sysid)
    others = f" of {len(seen)} vehicles" if len(seen) > 1 else ""
    return data, f"{path.name} (vehicle sysid {chosen}{others})"


def _log_kind(path: Path) -> str:
    if not path.is_file():
        raise FileNotFoundError(f"no such log file: {path}")
    if path.stat().st_size == 0:
        raise ValueError(f"{path}: the log file is empty")
    with path.open("rb") as f:
        magic = f.read(7)
    if magic == ULOG_MAGIC:
        return "ulog"
    if magic[:3] == DATAFLASH_FMT_HEAD:
        return "dataflash"
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return "csv"
    if suffix in (".tlog", ".mavlink", ".raw"):
        return "tlog"
    with path.open("rb") as f:
        head = f.read(4096)
    if len(head) > 8 and head[8] in (0xFD, 0xFE):  # 8-byte timestamp, then a MAVLink 2 / 1 magic byte
        return "tlog"
    header = head.lstrip().split(b"\n", 1)[0]
    if b"time_us" in (name.strip().strip(b'"') for name in header.split(b",")):
        return "csv"
    raise ValueError(f"{path}: not a truth.csv (a header naming time_us), a MAVLink .tlog, a ULog or a DataFlash log")


def _check_header(path: Path, header_line: str) -> list[str]:
    names = [name.strip().strip('"') for name in header_line.strip().split(",")]
    missing = [name for name in TRUTH_CSV_NEEDS if name not in names]
    if missing:
        raise ValueError(f"{path}: not a truth.csv, missing columns: {', '.join(missing)}")
    duplicated = sorted({name for name in names if names.count(name) > 1})
    if duplicated:
        raise ValueError(f"{path}: duplicated columns: {', '.join(duplicated)}")
    return names


def _load_truth_csv(path: Path) -> dict[str, np.ndarray]:
    with path.open("r", newline="", errors="replace") as f:
        header = f.readline()
    names = _check_header(path, header)
    try:  # fast path: all numeric, every row complete
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data" is reported below
            table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=float)
        columns = {name: table[:, i] for i, name in enumerate(names)} if table.size else None
        if table.shape[0] and table.shape[1] != len(names):
            raise ValueError("column count")
    except ValueError:
        columns = _load_csv_slowly(path, names)
    if columns is None or len(columns["time_us"]) == 0:
        raise ValueError(f"{path}: the truth.csv has a header but no data rows")
    data = {name: np.ascontiguousarray(values) for name, values in columns.items()}
    time_s = data["time_us"] * 1e-6
    data["time_s"] = time_s
    for key in TIME_KEYS:
        data[key] = time_s
    return data


def _load_csv_slowly(path: Path, names: list[str]) -> dict[str, np.ndarray] | None:
    """Row by row: copes with empty cells (NaN), text columns, and a last row still being written."""
    with path.open("r", newline="", errors="replace") as f:
        text = f.read()
    rows = list(csv.reader(text.splitlines()[1:]))
    rows = [row for row in rows if row]
    if rows and (not text.endswith(("\n", "\r")) or len(rows[-1]) != len(names)):
        rows.pop()  # the writer is mid-line
    if not rows:
        return None
    for number, row in enumerate(rows, start=2):
        if len(row) != len(names):
            raise ValueError(f"{path}: line {number} has {len(row)} fields, the header has {len(names)}")
    columns: dict[str, np.ndarray] = {}
    for i, name in enumerate(names):
        cells = [row[i].strip() for row in rows]
        try:
            columns[name] = np.array([float(c) if c else math.nan for c in cells])
        except ValueError:
            if name in TRUTH_CSV_NEEDS:
                bad = next(c for c in cells if c and not _is_float(c))
                raise ValueError(f"{path}: column {name} is not numeric (e.g. {bad!r})") from None
            columns[name] = np.array(cells)
    return columns


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _mavutil():
    os.environ.setdefault("MAVLINK20", "1")  # as gcs_scripts.mission_client: MAVLink 2 unless told otherwise
    from pymavlink import mavutil
    return mavutil


def _open_tlog(path: Path):
    """pymavlink's tlog reader. Not `mavlink_connection(path)`: that picks a reader from the path
    string (".bin" is a DataFlash log, a ':' a UDP address, a "/bin/" directory runs the file)."""
    mavutil = _mavutil()
    conn = mavutil.mavlogfile(str(path), robust_parsing=True)
    if conn.WIRE_PROTOCOL_VERSION != "2.0":
        # mavutil was imported for MAVLink 1 elsewhere in this process; a v2 parser reads both
        dialect = importlib.import_module(f"pymavlink.dialects.v20.{mavutil.current_dialect}")
        conn.mav = dialect.MAVLink(conn, srcSystem=conn.source_system, srcComponent=conn.source_component)
        conn.mav.robust_parsing = True
        conn.WIRE_PROTOCOL_VERSION = "2.0"
        conn.first_byte = False
    return conn


def _is_autopilot_heartbeat(msg) -> bool:
    return msg.autopilot != _MAV_AUTOPILOT_INVALID and msg.type not in _NOT_AUTOPILOT_TYPES


def _load_tlog(path: Path, sysid: int | None) -> tuple[dict[str, np.ndarray], int, list[int]]:
    """(arrays for one vehicle, its sysid, every autopilot sysid in the log in order of appearance)."""
    wanted = {"HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE", "ACTUATOR_OUTPUT_STATUS", "POSITION_TARGET_LOCAL_NED",
              "NAMED_VALUE_FLOAT"}
    named: dict[tuple[int, int], tuple[int, dict[str, float]]] = {}  # source -> (time_boot_ms, names so far)
    rows: dict[tuple[int, int], dict[str, list]] = {}  # (sysid, compid) -> type -> [(time_us, values)]
    autopilots: dict[int, int] = {}  # sysid -> compid of its autopilot (the first one to send a heartbeat)
    first_us = None
    good = 0
    conn = _open_tlog(path)
    try:
        while True:
            msg = conn.recv_match(blocking=False)
            if msg is None:
                break
            kind = msg.get_type()
            if kind == "BAD_DATA":
                continue
            good += 1
            t_us = int(round(msg._timestamp * 1e6))
            if first_us is None:
                first_us = t_us
            if kind not in wanted:
                continue
            source = (msg.get_srcSystem(), msg.get_srcComponent())
            if kind == "NAMED_VALUE_FLOAT":
                row = _named_actuator_row(named, source, msg)
                if row is not None:
                    rows.setdefault(source, {}).setdefault(kind, []).append((t_us, row))
                continue
            if kind == "HEARTBEAT":
                if not _is_autopilot_heartbeat(msg):
                    continue
                autopilots.setdefault(source[0], source[1])
                values = (1.0 if msg.base_mode & _MAV_MODE_FLAG_SAFETY_ARMED else 0.0,)
            elif kind == "LOCAL_POSITION_NED":
                values = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
            elif kind == "ATTITUDE":
                values = (msg.roll, msg.pitch, msg.yaw)
            elif kind == "ACTUATOR_OUTPUT_STATUS":
                values = tuple(v if _output_active(msg.active, i) else math.nan
                               for i, v in enumerate(msg.actuator[:6]))
            else:  # POSITION_TARGET_LOCAL_NED
                usable = msg.coordinate_frame == _MAV_FRAME_LOCAL_NED and not msg.type_mask & _POSITION_IGNORE_BITS
                values = (msg.x, msg.y, msg.z) if usable else (math.nan,) * 3
            rows.setdefault(source, {}).setdefault(kind, []).append((t_us, values))
    finally:
        conn.close()
    if good == 0:
        raise ValueError(f"{path}: no MAVLink messages in this file (not a .tlog?)")
    if not autopilots:
        raise ValueError(f"{path}: no autopilot heartbeat in this tlog ({good} messages from other components)")
    seen = list(autopilots)
    chosen = seen[0] if sysid is None else sysid
    if chosen not in autopilots:
        raise ValueError(f"{path}: no vehicle with sysid {chosen}; vehicles in this log: {seen}")
    source = rows.get((chosen, autopilots[chosen]), {})

    def group(kind: str, time_key: str, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
        samples = source.get(kind, [])
        times = np.array([t for t, _ in samples], dtype=np.int64).reshape(-1)
        values = np.array([v for _, v in samples], dtype=float).reshape(-1, len(keys))
        out = {time_key: (times - first_us) * 1e-6}
        out.update({key: values[:, i].copy() for i, key in enumerate(keys)})
        return out

    data: dict[str, np.ndarray] = {}
    data.update(group("LOCAL_POSITION_NED", "position_time_s", POSITION_KEYS))
    data.update(group("ATTITUDE", "attitude_time_s", ATTITUDE_KEYS))
    # the rotor speeds and arm displacements by name where the vehicle sends them (this emulator: on
    # PX4, ACTUATOR_OUTPUT_STATUS carries pulse widths), else ACTUATOR_OUTPUT_STATUS
    actuators = "NAMED_VALUE_FLOAT" if source.get("NAMED_VALUE_FLOAT") else "ACTUATOR_OUTPUT_STATUS"
    data.update(group(actuators, "actuator_time_s", ACTUATOR_KEYS))
    data.update(group("HEARTBEAT", "heartbeat_time_s", ("armed",)))
    data.update(group("POSITION_TARGET_LOCAL_NED", "setpoint_time_s", SETPOINT_KEYS))
    return data, chosen, seen


def _groups(**series: tuple[np.ndarray, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Every key of `load_log`: each group's (times, {key: values}) given, the others empty."""
    layout = {"position_time_s": POSITION_KEYS, "attitude_time_s": ATTITUDE_KEYS,
              "actuator_time_s": ACTUATOR_KEYS, "heartbeat_time_s": ("armed",), "setpoint_time_s": SETPOINT_KEYS}
    data: dict[str, np.ndarray] = {}
    for time_key, keys in layout.items():
        times, values = series.get(time_key.removesuffix("_time_s"), (np.zeros(0), {}))
        data[time_key] = np.asarray(times, dtype=float)
        for key in keys:
            data[key] = np.asarray(values.get(key, np.full(len(times), math.nan)), dtype=float)
        data.update({k: np.asarray(v, dtype=float) for k, v in values.items() if k not in keys})
    return data


def _euler(qw, qx, qy, qz) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZYX Euler angles of the body-to-NED quaternions, as arrays."""
    roll = np.arctan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    pitch = np.arcsin(np.clip(2 * (qw * qy - qz * qx), -1.0, 1.0))
    yaw = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return roll, pitch, yaw


def _load_ulog(path: Path) -> dict[str, np.ndarray]:
    try:
        from pyulog import ULog
    except ImportError:
        raise ImportError(f"reading a ULog needs pyulog: {PLOT_EXTRA_HINT}") from None
    try:
        ulog = ULog(str(path))
    except Exception as exc:  # pyulog raises its own and struct errors on a damaged file
        raise ValueError(f"{path}: not a readable ULog ({exc})") from None
    topics = {d.name: d.data for d in ulog.data_list if d.multi_id == 0}

    def seconds(topic):
        return topic["timestamp"] * 1e-6

    series = {}
    if (lpos := topics.get("vehicle_local_position")) is not None:
        fields = (lpos[k] for k in ("x", "y", "z", "vx", "vy", "vz"))
        series["position"] = (seconds(lpos), dict(zip(POSITION_KEYS, fields)))
    if (att := topics.get("vehicle_attitude")) is not None:
        series["attitude"] = (seconds(att), dict(zip(ATTITUDE_KEYS, _euler(*(att[f"q[{i}]"] for i in range(4))))))
    if (sp := topics.get("vehicle_local_position_setpoint")) is not None:
        series["setpoint"] = (seconds(sp), dict(zip(SETPOINT_KEYS, (sp["x"], sp["y"], sp["z"]))))
    if (status := topics.get("vehicle_status")) is not None:
        series["heartbeat"] = (seconds(status), {"armed": (status["arming_state"] == PX4_ARMING_STATE_ARMED) * 1.0})
    command, arms = topics.get("slidequad_actuator_command"), topics.get("slidequad_arm_state")
    if command is not None:
        t = seconds(command)
        values = {f"rotor{i + 1}_radps": command[f"rotor_speed_radps[{i}]"] for i in range(4)}
        values.update(arm_x_cmd_m=command["arm_displacement_m[0]"], arm_y_cmd_m=command["arm_displacement_m[1]"])
        if arms is not None:
            values.update(arm_x_m=np.interp(t, seconds(arms), arms["displacement_m[0]"]),
                          arm_y_m=np.interp(t, seconds(arms), arms["displacement_m[1]"]))
        series["actuator"] = (t, values)
    if not series:
        raise ValueError(f"{path}: the ULog has none of the topics plotted (vehicle_local_position, ...)")
    return _groups(**series)


def _load_dataflash(path: Path) -> dict[str, np.ndarray]:
    from pymavlink import DFReader
    try:
        reader = DFReader.DFReader_binary(str(path))
    except Exception as exc:  # DFReader raises what struct and its parser raise on a damaged file
        raise ValueError(f"{path}: not a readable DataFlash log ({exc})") from None
    rows: dict[str, list] = {}
    fields = {"XKF1": ("PN", "PE", "PD", "VN", "VE", "VD"), "ATT": ("Roll", "Pitch", "Yaw"), "EV": ("Id",),
              "SQR": ("W1", "W2", "W3", "W4"), "SQA": ("ArmX", "ArmY", "CmdX", "CmdY")}
    last_us = 0
    while (m := reader.recv_msg()) is not None:
        kind = m.get_type()
        last_us = max(last_us, getattr(m, "TimeUS", 0))
        if kind in fields and not (kind == "XKF1" and m.C != 0):
            rows.setdefault(kind, []).append((m.TimeUS, *(getattr(m, f) for f in fields[kind])))
    tables = {kind: np.array(r, dtype=float) for kind, r in rows.items()}
    series = {}
    if "XKF1" in tables:
        t = tables["XKF1"]
        series["position"] = (t[:, 0] * 1e-6, dict(zip(POSITION_KEYS, t[:, 1:7].T)))
    if "ATT" in tables:
        t = tables["ATT"]
        series["attitude"] = (t[:, 0] * 1e-6, dict(zip(ATTITUDE_KEYS, np.radians(t[:, 1:4]).T)))
    if "EV" in tables:
        events = [(us, 1.0 if ev == ARDUPILOT_EV_ARMED else 0.0) for us, ev in tables["EV"]
                  if ev in (ARDUPILOT_EV_ARMED, ARDUPILOT_EV_DISARMED)]
        events.append((last_us, events[-1][1] if events else 0.0))  # the state holds to the log's end
        series["heartbeat"] = (np.array([us for us, _ in events]) * 1e-6, {"armed": np.array([a for _, a in events])})
    if "SQA" in tables:
        arms = tables["SQA"]
        t = arms[:, 0] * 1e-6
        values = dict(arm_x_m=arms[:, 1], arm_y_m=arms[:, 2], arm_x_cmd_m=arms[:, 3], arm_y_cmd_m=arms[:, 4])
        if "SQR" in tables:
            rotors = tables["SQR"]
            values.update({f"rotor{i}_radps": np.interp(t, rotors[:, 0] * 1e-6, rotors[:, i]) for i in range(1, 5)})
        series["actuator"] = (t, values)
    if not series:
        raise ValueError(f"{path}: the DataFlash log has none of the messages plotted (XKF1, ATT, ...)")
    return _groups(**series)


def _named_actuator_row(named: dict, source: tuple[int, int], msg) -> tuple[float, ...] | None:
    """The ACTUATOR_KEYS row once a batch (one time_boot_ms) has had all of NAMED_ACTUATOR_NAMES."""
    name = msg.name if isinstance(msg.name, str) else msg.name.decode(errors="replace")
    name = name.rstrip("\x00")
    if name not in NAMED_ACTUATOR_NAMES:
        return None
    boot_ms, values = named.get(source, (None, {}))
    if boot_ms != msg.time_boot_ms:
        boot_ms, values = msg.time_boot_ms, {}
    values[name] = msg.value
    named[source] = (boot_ms, values)
    if len(values) < len(NAMED_ACTUATOR_NAMES):
        return None
    named[source] = (boot_ms, {})
    return tuple(values[n] for n in NAMED_ACTUATOR_NAMES)


def _output_active(active: int, index: int) -> bool:
    """ACTUATOR_OUTPUT_STATUS.active is a count of outputs (PX4); some senders put a bitmask there
    (this emulator sends 0b111111). Up to 32 it is read as a count, above as a bitmask."""
    return index < active if active <= 32 else bool(active >> index & 1)


# ---------------------------------------------------------------------------------------------- figures
def _figure(**kwargs):
    """A matplotlib Figure drawn by the Agg backend (no screen, no pyplot state)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise ImportError(PLOT_EXTRA_HINT) from None
    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def _legend(ax, samples: int, **kwargs) -> None:
    """loc="best" costs time proportional to the points drawn: fixed corner for long logs."""
    ax.legend(loc="best" if samples <= 20_000 else "upper right", fontsize="small", **kwargs)


def _has(data: dict, *keys: str) -> bool:
    return all(k in data and data[k].size and np.isfinite(data[k].astype(float)).any() for k in keys)


def _shade_armed(ax, data: dict) -> None:
    """Light grey behind the armed intervals (from the heartbeat or the armed column)."""
    if not _has(data, "armed"):
        return
    t, armed = data["heartbeat_time_s"], data["armed"] > 0.5
    if not armed.any() or armed.all():
        return
    edges = np.flatnonzero(np.diff(armed.astype(int))) + 1
    starts = np.concatenate(([0], edges))
    ends = np.concatenate((edges, [len(t)]))
    labelled = False
    for s, e in zip(starts, ends):
        if armed[s]:
            ax.axvspan(t[s], t[min(e, len(t) - 1)], color="0.85", alpha=0.5, lw=0,
                       label=None if labelled else "armed")
            labelled = True


def _series(data: dict, truth_csv: bool) -> list[tuple[str, str, str]]:
    """(key prefix, label, line style): truth solid, estimate dashed (setpoints are dotted)."""
    if not truth_csv:  # a tlog has only what the vehicle reports: nothing to tell it from
        return [("est_", "vehicle estimate", "-")]
    return [("true_", "truth", "-"), ("est_", "estimate", "--")]


def _plot_position(data: dict, truth_csv: bool, title: str, path: Path) -> Path | None:
    if not _has(data, "est_north_m"):
        return None
    fig = _figure(figsize=(12, 7.5))
    grid = fig.add_gridspec(3, 2, width_ratios=(1.6, 1.0))
    axes = [fig.add_subplot(grid[0, 0])]
    axes += [fig.add_subplot(grid[i, 0], sharex=axes[0]) for i in (1, 2)]
    plan = fig.add_subplot(grid[:, 1])
    t = data["position_time_s"]
    with_setpoint = _has(data, "sp_north_m")
    components = (("north_m", "north [m]", 1.0), ("east_m", "east [m]", 1.0), ("down_m", "altitude (up) [m]", -1.0))
    for ax, (suffix, ylabel, sign) in zip(axes, components):
        for prefix, label, style in _series(data, truth_csv):
            ax.plot(t, sign * data[prefix + suffix], style, lw=1, label=label)
        if with_setpoint:
            ax.plot(data["setpoint_time_s"], sign * data["sp_" + suffix], ":", color="k", lw=1.2, label="setpoint")
        _shade_armed(ax, data)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"{title}: position")
    _legend(axes[0], len(t))
    axes[-1].set_xlabel("time [s]")
    for prefix, label, style in _series(data, truth_csv):
        plan.plot(data[prefix + "east_m"], data[prefix + "north_m"], style, lw=1, label=label)
    if with_setpoint:
        plan.plot(data["sp_east_m"], data["sp_north_m"], ":", color="k", lw=1.2, label="setpoint")
    first = "true_" if truth_csv else "est_"
    north, east = data[first + "north_m"], data[first + "east_m"]
    plan.plot(east[:1], north[:1], "o", color="g", ms=5, label="start")
    plan.plot(east[-1:], north[-1:], "s", color="r", ms=5, label="end")
    plan.set_xlabel("y (east) [m]")
    plan.set_ylabel("x (north) [m]")
    plan.set_aspect("equal", adjustable="datalim")
    plan.grid(True, alpha=0.3)
    plan.set_title("plan view (N-E)")
    _legend(plan, len(t))
    return _save(fig, path)


def _break_wraps(t: np.ndarray, values_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t, angle) with a NaN wherever the angle jumps by over 180 degrees: no line across the wrap."""
    jumps = np.flatnonzero(np.abs(np.diff(values_deg)) > 180.0) + 1
    return np.insert(t.astype(float), jumps, np.nan), np.insert(values_deg.astype(float), jumps, np.nan)


def _plot_attitude(data: dict, truth_csv: bool, title: str, path: Path) -> Path | None:
    if not _has(data, "est_roll_rad"):
        return None
    fig = _figure(figsize=(8, 6.6))
    axes = fig.subplots(3, 1, sharex=True)
    t = data["attitude_time_s"]
    for ax, angle in zip(axes, ("roll", "pitch", "yaw")):
        for prefix, label, style in _series(data, truth_csv):
            deg = np.degrees(data[f"{prefix}{angle}_rad"])
            ax.plot(*(_break_wraps(t, deg) if angle == "yaw" else (t, deg)), style, lw=1, label=label)
        ax.set_ylabel(f"{angle} [deg]")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"{title}: attitude")
    _legend(axes[0], len(t))
    axes[-1].set_xlabel("time [s]")
    return _save(fig, path)


def _plot_rotors(data: dict, truth_csv: bool, title: str, path: Path) -> Path | None:
    keys = [f"rotor{i}_radps" for i in range(1, 5)]
    if not any(_has(data, k) for k in keys):
        return None
    fig = _figure(figsize=(8, 3.8))
    ax = fig.subplots()
    t = data["actuator_time_s"]
    for i, key in enumerate(keys, start=1):
        ax.plot(t, data[key], lw=1, label=f"rotor {i}")
    _shade_armed(ax, data)
    ax.set_ylabel("rotor speed [rad/s]")
    ax.set_xlabel("time [s]")
    ax.grid(True, alpha=0.3)
    ax.set_title(f"{title}: rotor speeds" + ("" if truth_csv else " (vehicle report)"))
    _legend(ax, len(t), ncol=5)
    return _save(fig, path)


def _plot_arms(data: dict, truth_csv: bool, title: str, path: Path) -> Path | None:
    if not (_has(data, "arm_x_m") or _has(data, "arm_y_m")):
        return None
    fig = _figure(figsize=(8, 4.8))
    axes = fig.subplots(2, 1, sharex=True)
    t = data["actuator_time_s"]
    for ax, axis in zip(axes, ("x", "y")):
        ax.plot(t, 1000.0 * data[f"arm_{axis}_m"], "-", lw=1, label="measured")
        if _has(data, f"arm_{axis}_cmd_m"):
            ax.plot(t, 1000.0 * data[f"arm_{axis}_cmd_m"], "--", lw=1, label="commanded")
        ax.set_ylabel(f"d{axis.upper()} [mm]")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"{title}: arm displacements")
    _legend(axes[0], len(t))
    axes[-1].set_xlabel("time [s]")
    return _save(fig, path)


def plot_log(path, out_dir, sysid: int | None = None) -> list[Path]:
    """Write position.png, attitude.png, rotors.png and arms.png for LOG into out_dir.

    A figure whose signals the log lacks (e.g. a tlog without ACTUATOR_OUTPUT_STATUS) is not
    written; the paths of the files written are returned. Raises ImportError without matplotlib.
    """
    _figure()  # fail on a missing matplotlib before reading a long log
    path = Path(path)
    data, title = _load(path, sysid)
    truth_csv = "true_north_m" in data
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [
        _plot_position(data, truth_csv, title, out / "position.png"),
        _plot_attitude(data, truth_csv, title, out / "attitude.png"),
        _plot_rotors(data, truth_csv, title, out / "rotors.png"),
        _plot_arms(data, truth_csv, title, out / "arms.png"),
    ]
    paths = [p for p in written if p is not None]
    if not paths:
        raise ValueError(f"{path}: nothing to plot (no position, attitude, rotor or arm data)")
    return paths
