"""A nuPlan log DB (SQLite, opened read-only): schema check and the queries scene export needs.

Tokens are 8-byte BLOBs (bound as bytes, shown as hex); timestamps are
microseconds; ``ego_pose`` and ``lidar_box`` are in the global (UTM) frame;
ego velocities and accelerations are in the ego frame (see
``docs/nuplan-format.md``, the log DB).
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np

from drivemrp.errors import DriveMRPError
from drivemrp.sim.frames import quaternion_yaw

REQUIRED_COLUMNS: dict[str, tuple[str, ...]] = {
    "log": ("token", "vehicle_name", "date", "timestamp", "logfile", "location", "map_version"),
    "ego_pose": ("token", "log_token", "timestamp", "x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz",
                 "acceleration_x", "acceleration_y", "acceleration_z"),
    "lidar": ("token", "log_token", "channel", "model", "translation", "rotation"),
    "lidar_pc": ("token", "next_token", "prev_token", "ego_pose_token", "lidar_token", "scene_token", "filename",
                 "timestamp"),
    "lidar_box": ("token", "lidar_pc_token", "track_token", "next_token", "prev_token", "x", "y", "z", "width",
                  "length", "height", "vx", "vy", "vz", "yaw", "confidence"),
    "track": ("token", "category_token", "width", "length", "height"),
    "category": ("token", "name", "description"),
    "scene": ("token", "log_token", "name", "goal_ego_pose_token", "roadblock_ids"),
    "scenario_tag": ("token", "lidar_pc_token", "type", "agent_track_token"),
    "traffic_light_status": ("token", "lidar_pc_token", "lane_connector_id", "status"),
    "camera": ("token", "log_token", "channel", "model", "translation", "rotation", "intrinsic", "distortion",
               "width", "height"),
    "image": ("token", "next_token", "prev_token", "ego_pose_token", "camera_token", "filename_jpg", "timestamp"),
}


class LogDB:
    """One log file. Use as a context manager; every error names the file and the table."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.is_file():
            raise DriveMRPError(f"{self.path}: log DB not found")
        with open(self.path, "rb") as handle:
            if handle.read(16) != b"SQLite format 3\x00":
                raise DriveMRPError(f"{self.path}: not an SQLite file")
        try:
            self.connection = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True)
        except sqlite3.Error as exc:
            raise DriveMRPError(f"{self.path}: cannot open ({exc})") from None
        self.connection.row_factory = sqlite3.Row
        self._check_schema()

    def __enter__(self) -> "LogDB":
        return self

    def __exit__(self, *exc) -> None:
        self.connection.close()

    def _check_schema(self) -> None:
        for table, columns in REQUIRED_COLUMNS.items():
            present = {row["name"] for row in self.connection.execute(f"PRAGMA table_info({table})")}
            if not present:
                raise DriveMRPError(f"{self.path}: table '{table}' is missing (expected the 12 nuPlan tables)")
            missing = [c for c in columns if c not in present]
            if missing:
                raise DriveMRPError(f"{self.path}: table '{table}' lacks column(s) {', '.join(missing)}")

    def query(self, sql: str, params: tuple = (), table: str = "") -> list[sqlite3.Row]:
        try:
            return self.connection.execute(sql, params).fetchall()
        except sqlite3.Error as exc:
            raise DriveMRPError(f"{self.path}: query on '{table}' failed ({exc})") from None

    def log_row(self) -> sqlite3.Row:
        rows = self.query("SELECT * FROM log", table="log")
        if not rows:
            raise DriveMRPError(f"{self.path}: table 'log' is empty")
        return rows[0]

    def merged_lidar_token(self) -> bytes:
        rows = self.query("SELECT token FROM lidar WHERE channel = 'MergedPointCloud'", table="lidar")
        if not rows:
            rows = self.query("SELECT token FROM lidar", table="lidar")
        if not rows:
            raise DriveMRPError(f"{self.path}: table 'lidar' is empty")
        return rows[0]["token"]

    def ego_sweeps(self) -> dict[str, np.ndarray]:
        """Every MergedPointCloud sweep with its ego pose, by time: arrays of length N (20 Hz)."""
        rows = self.query(
            "SELECT lp.token AS token, lp.timestamp AS t, ep.x, ep.y, ep.qw, ep.qx, ep.qy, ep.qz, ep.vx, ep.vy, "
            "ep.acceleration_x AS ax, ep.acceleration_y AS ay FROM lidar_pc lp "
            "JOIN ego_pose ep ON ep.token = lp.ego_pose_token WHERE lp.lidar_token = ? ORDER BY lp.timestamp",
            (self.merged_lidar_token(),), table="lidar_pc")
        if not rows:
            raise DriveMRPError(f"{self.path}: no lidar_pc rows joined to ego_pose (an empty log)")
        dangling = self.query(
            "SELECT lp.ego_pose_token AS t FROM lidar_pc lp LEFT JOIN ego_pose ep ON ep.token = lp.ego_pose_token "
            "WHERE lp.lidar_token = ? AND ep.token IS NULL LIMIT 1", (self.merged_lidar_token(),), table="lidar_pc")
        if dangling:
            raise DriveMRPError(f"{self.path}: lidar_pc.ego_pose_token {dangling[0]['t'].hex()} is an unknown token "
                                f"(no such ego_pose)")
        out = {"token": [r["token"] for r in rows]}
        for key in ("t", "x", "y", "qw", "qx", "qy", "qz", "vx", "vy", "ax", "ay"):
            values = np.array([r[key] for r in rows], dtype=np.float64)
            if key != "t" and not np.isfinite(values).all():
                bad = int(np.flatnonzero(~np.isfinite(values))[0])
                raise DriveMRPError(f"{self.path}: ego_pose.{key} is NaN/inf at lidar_pc {rows[bad]['token'].hex()}")
            out[key] = values
        return out

    def all_boxes(self, sweep_tokens: list[bytes]) -> dict[str, np.ndarray]:
        """Every ``lidar_box`` of the log's sweeps as arrays sorted by sweep index (one query per log).

        Keys: sweep (index into ``sweep_tokens``), track (index into ``tracks``), x, y, yaw, vx, vy, length,
        width, height (float64) and category (names, per track in ``track_categories``); plus ``tracks``.
        """
        index = {tok: i for i, tok in enumerate(sweep_tokens)}
        rows = self.query(
            "SELECT lb.lidar_pc_token AS sweep, lb.track_token AS track, lb.x, lb.y, lb.yaw, lb.vx, lb.vy, "
            "lb.length, lb.width, lb.height, c.name AS category FROM lidar_box lb "
            "JOIN track t ON t.token = lb.track_token JOIN category c ON c.token = t.category_token",
            table="lidar_box")
        rows = [r for r in rows if r["sweep"] in index]
        dangling = self.query("SELECT lb.track_token AS t FROM lidar_box lb LEFT JOIN track t ON t.token = "
                              "lb.track_token LEFT JOIN category c ON c.token = t.category_token "
                              "WHERE t.token IS NULL OR c.token IS NULL LIMIT 1", table="lidar_box")
        if dangling:
            raise DriveMRPError(f"{self.path}: lidar_box.track_token {dangling[0]['t'].hex()} is an unknown token "
                                f"(no such track, or its category is missing)")
        tracks, categories, track_index = [], [], {}
        for row in rows:
            if row["track"] not in track_index:
                track_index[row["track"]] = len(tracks)
                tracks.append(row["track"])
                categories.append(row["category"])
        out = {"sweep": np.array([index[r["sweep"]] for r in rows], dtype=np.int64),
               "track": np.array([track_index[r["track"]] for r in rows], dtype=np.int64),
               "tracks": tracks, "track_categories": categories}
        for key in ("x", "y", "yaw", "vx", "vy", "length", "width", "height"):
            out[key] = np.array([np.nan if r[key] is None else r[key] for r in rows], dtype=np.float64)
        order = np.argsort(out["sweep"], kind="stable")
        for key in ("sweep", "track", "x", "y", "yaw", "vx", "vy", "length", "width", "height"):
            out[key] = out[key][order]
        return out

    def traffic_lights(self, sweep_token: bytes) -> dict[int, str]:
        rows = self.query("SELECT lane_connector_id, status FROM traffic_light_status WHERE lidar_pc_token = ?",
                          (sweep_token,), table="traffic_light_status")
        return {int(r["lane_connector_id"]): str(r["status"]).lower() for r in rows}

    def scenario_types(self) -> dict[bytes, tuple[str, ...]]:
        """Every scenario tag of each tagged sweep, sorted (a sweep often carries several: the devkit filters
        on all of them, then picks)."""
        rows = self.query("SELECT lidar_pc_token, type FROM scenario_tag WHERE type IS NOT NULL ORDER BY type",
                          table="scenario_tag")
        tags: dict[bytes, list[str]] = {}
        for r in rows:
            tags.setdefault(r["lidar_pc_token"], [])
            if r["type"] not in tags[r["lidar_pc_token"]]:
                tags[r["lidar_pc_token"]].append(str(r["type"]))
        return {token: tuple(types) for token, types in tags.items()}

    def mission_goal(self, sweep_token: bytes) -> tuple[float, float, float] | None:
        """The goal pose (x, y, yaw; global) of the sweep's scene, if it has one."""
        rows = self.query("SELECT ep.x, ep.y, ep.qw, ep.qx, ep.qy, ep.qz FROM lidar_pc lp JOIN scene s ON "
                          "s.token = lp.scene_token JOIN ego_pose ep ON ep.token = s.goal_ego_pose_token "
                          "WHERE lp.token = ?", (sweep_token,), table="scene")
        if not rows:
            return None
        r = rows[0]
        return float(r["x"]), float(r["y"]), float(quaternion_yaw(r["qw"], r["qx"], r["qy"], r["qz"]))

    def camera(self, channel: str = "CAM_F0") -> sqlite3.Row | None:
        rows = self.query("SELECT * FROM camera WHERE channel = ?", (channel,), table="camera")
        return rows[0] if rows else None

    def images(self, camera_token: bytes) -> tuple[np.ndarray, list[str]]:
        rows = self.query("SELECT timestamp, filename_jpg FROM image WHERE camera_token = ? ORDER BY timestamp",
                          (camera_token,), table="image")
        return np.array([r["timestamp"] for r in rows], dtype=np.int64), [r["filename_jpg"] for r in rows]
