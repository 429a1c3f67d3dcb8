"""QGroundControl ``.plan`` files: one vehicle's mission as QGroundControl and MAVSDK read it.

    write_plan(path, items, home=(lat, lon, alt_amsl), cruise_m_s=5.2)
    items = read_plan(path)                # [MissionItemInt, ...], ready for upload_mission()

A plan file is JSON (``"fileType": "Plan"``) whose ``mission.items`` are ``SimpleItem`` objects:
``command``, ``frame``, ``params`` (param1..4, latitude and longitude in degrees, altitude; an
undefined parameter is ``null``), ``autoContinue``. Navigation items are written in
MAV_FRAME_GLOBAL_RELATIVE_ALT (3, metres above home), the others in MAV_FRAME_MISSION (2). The
firmware and vehicle are PX4 (12) and a quadrotor (2); the geofence and rally points are empty.
Reading accepts what this module writes and QGroundControl's own simple items; a complex item
(a survey, a corridor scan) is refused with :class:`PlanFileError` naming its index.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

from hgam_fly.errors import PlanFileError
from hgam_fly.jsonio import write_json
from hgam_fly.link.mission_client import MissionItemInt
from hgam_fly.link.px4 import MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV_FRAME_MISSION

MAV_AUTOPILOT_PX4, MAV_TYPE_QUADROTOR = 12, 2


def _json_number(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def plan_document(items: Sequence[MissionItemInt], home: Sequence[float], cruise_m_s: float) -> dict:
    """The JSON document of a plan file for ``items`` (home = lat_deg, lon_deg, alt_m AMSL)."""
    out = []
    for k, it in enumerate(items):
        global_frame = it.frame == MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        lat, lon = (it.x / 1e7, it.y / 1e7) if global_frame else (0.0, 0.0)
        params = [it.param1, it.param2, it.param3, it.param4, lat, lon, it.z if global_frame else 0.0]
        out.append({
            "type": "SimpleItem", "autoContinue": bool(it.autocontinue), "command": int(it.command),
            "doJumpId": k + 1, "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT if global_frame else MAV_FRAME_MISSION,
            "params": [_json_number(p) for p in params],
            **({"Altitude": float(it.z), "AltitudeMode": 1, "AMSLAltAboveTerrain": None} if global_frame else {}),
        })
    return {
        "fileType": "Plan", "version": 1, "groundStation": "hgam-fly",
        "mission": {"version": 2, "firmwareType": MAV_AUTOPILOT_PX4, "vehicleType": MAV_TYPE_QUADROTOR,
                    "cruiseSpeed": float(cruise_m_s), "hoverSpeed": float(cruise_m_s),
                    "plannedHomePosition": [float(home[0]), float(home[1]), float(home[2])], "items": out},
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
    }


def write_plan(path: str | Path, items: Sequence[MissionItemInt], home: Sequence[float], cruise_m_s: float) -> Path:
    """Write ``items`` as a QGroundControl plan file (atomically); returns the path."""
    path = Path(path)
    write_json(path, plan_document(items, home, cruise_m_s))
    return path


def read_plan(path: str | Path) -> list[MissionItemInt]:
    """The mission items of a plan file, as MISSION_ITEM_INT contents (see the module docstring)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise PlanFileError(f"{path}: cannot read it as a QGroundControl plan ({err}).") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise PlanFileError(f"{path}: not a QGroundControl plan (\"fileType\" must be \"Plan\").")
    mission = doc.get("mission")
    raw = mission.get("items") if isinstance(mission, dict) else None
    if not isinstance(raw, list):
        raise PlanFileError(f"{path}: no mission.items list.")
    items = []
    for k, entry in enumerate(raw):
        if not isinstance(entry, dict) or entry.get("type") != "SimpleItem":
            kind = entry.get("complexItemType", entry.get("type")) if isinstance(entry, dict) else type(entry).__name__
            raise PlanFileError(f"{path}: mission item {k} is a {kind!r}; only simple items can be flown here "
                                "(open the plan in QGroundControl and convert it to waypoints).")
        params = entry.get("params")
        if not (isinstance(params, list) and len(params) == 7):
            raise PlanFileError(f"{path}: mission item {k} needs \"params\", a list of 7 numbers or nulls.")
        try:
            p = [math.nan if v is None else float(v) for v in params]
            frame, command = int(entry["frame"]), int(entry["command"])
        except (KeyError, TypeError, ValueError):
            raise PlanFileError(f"{path}: mission item {k} has a bad \"frame\", \"command\" or \"params\".") from None
        global_frame = frame != MAV_FRAME_MISSION
        items.append(MissionItemInt(
            command, frame=MAV_FRAME_GLOBAL_RELATIVE_ALT_INT if frame == MAV_FRAME_GLOBAL_RELATIVE_ALT else frame,
            param1=p[0], param2=p[1], param3=p[2], param4=p[3],
            x=round(p[4] * 1e7) if global_frame and math.isfinite(p[4]) else 0,
            y=round(p[5] * 1e7) if global_frame and math.isfinite(p[5]) else 0,
            z=p[6] if math.isfinite(p[6]) else 0.0, autocontinue=1 if entry.get("autoContinue", True) else 0))
    return items
