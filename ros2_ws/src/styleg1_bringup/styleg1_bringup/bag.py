"""rosbag2 files for StyleG1 trials, written and read with `rosbags` (no rosbag2 binaries on PyPI).

- `typestore()`: ROS 2 Jazzy types plus the workspace's message definitions, parsed from the .msg files.
- `BagWriter`: writes serialized messages as they came off the wire, in MCAP (Jazzy's default storage) or
  sqlite3, and makes them durable every `flush_period` seconds (MCAP: the open chunk is closed and written;
  sqlite3: the transaction is committed), so a recorder killed mid-trial leaves every flushed message on disk.
- `repair_bag()`: a bag without metadata.yaml (writer never closed) is rebuilt from its .mcap (the chunks a
  killed writer left, read with the stock `mcap` reader) or its .db3 file.
- `read_bag()`: each topic as numpy arrays (one row per message), for metrics and plots; both storages.
"""
from __future__ import annotations

import shutil
import sqlite3
import struct
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from styleg1_ros.interfaces import TOPICS

BAG_VERSION = 8
STORAGES = ("mcap", "sqlite3")
DEFAULT_STORAGE = "mcap"


MSG_PACKAGES = ("style_msgs", "unitree_hg", "tf2_msgs")  # the workspace's own message packages


def msg_dir(package: str = "style_msgs") -> Path:
    from styleg1_common.paths import repo_root

    return repo_root() / "ros2_ws" / "src" / package / "msg"


@lru_cache(maxsize=1)
def typestore():
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for package in MSG_PACKAGES:
        for path in sorted(msg_dir(package).glob("*.msg")):
            types.update(get_types_from_msg(path.read_text(), f"{package}/msg/{path.stem}"))
    store.register(types)
    return store


class BagWriter:
    """Append-only rosbag2 (sqlite3) writer with periodic commits."""

    def __init__(self, path: Path, flush_period: float = 0.5, storage: str = DEFAULT_STORAGE):
        if storage not in STORAGES:
            raise ValueError(f"unknown bag storage {storage!r}; expected one of {STORAGES}")
        self.path = Path(path)
        self.storage = storage
        self.writer = _writer(self.path, storage)
        self.writer.open()
        self.store = typestore()
        self.conns: dict[str, Any] = {}
        self.flush_period = flush_period
        self._last_flush = time.monotonic()
        self.count = 0

    def add_topic(self, topic: str, msgtype: str) -> None:
        if topic not in self.conns:
            self.conns[topic] = self.writer.add_connection(topic, msgtype, typestore=self.store)
            self.flush()

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        self.writer.write(self.conns[topic], int(timestamp_ns), data)
        self.count += 1
        if time.monotonic() - self._last_flush >= self.flush_period:
            self.flush()

    def flush(self) -> None:
        storage = getattr(self.writer, "storage", None)
        if self.storage == "sqlite3":
            # rosbags' sqlite storage commits only on close; commit its open transaction ourselves.
            conn = getattr(storage, "conn", None)
            if conn is not None:
                conn.commit()
        elif storage is not None:
            # rosbags' MCAP storage keeps one chunk in memory until it is large; write what there is as a chunk
            # (a file without a summary, which repair_bag reads back record by record)
            chunk = storage.chunk
            if chunk.msgs or chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        self.writer.close()


def _writer(path: Path, storage: str) -> Writer:
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    return Writer(path, version=BAG_VERSION, storage_plugin=plugin)


def bag_storage(path: Path) -> str:
    """"mcap" or "sqlite3": the storage of a bag folder (from its files, so an unclosed bag is known too)."""
    path = Path(path)
    if list(path.glob("*.mcap")):
        return "mcap"
    if list(path.glob("*.db3")):
        return "sqlite3"
    raise FileNotFoundError(f"{path}: neither an .mcap nor a .db3 file")


def repair_bag(path: Path) -> bool:
    """Rebuild metadata.yaml of a bag whose writer died. Returns True if a repair was made."""
    path = Path(path)
    if (path / "metadata.yaml").is_file():
        return False
    if not list(path.glob("*.mcap")) and not list(path.glob("*.db3")):
        raise FileNotFoundError(f"{path}: no metadata.yaml and no .mcap / .db3 file; nothing to repair")
    storage = bag_storage(path)
    tmp = path.parent / f".{path.name}.repair"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    out = _writer(tmp / path.name, storage)
    out.open()
    if storage == "mcap":
        src = list(path.glob("*.mcap"))
        _copy_mcap_records(src[0], out)
    else:
        src = list(path.glob("*.db3"))
        _copy_sqlite_records(src[0], out)
    out.close()
    for f in src:
        f.rename(f.with_name(f.name + ".unindexed"))
    for f in (tmp / path.name).iterdir():
        shutil.move(str(f), path / f.name)
    shutil.rmtree(tmp)
    return True


def _copy_sqlite_records(db_path: Path, out: Writer) -> None:
    db = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True)
    topics = db.execute("SELECT id, name, type, serialization_format FROM topics").fetchall()
    defs = {t: (enc, d, h) for t, enc, d, h in db.execute(
        "SELECT topic_type, encoding, encoded_message_definition, type_description_hash FROM message_definitions")}
    conns = {}
    for tid, name, mtype, fmt in topics:
        _enc, msgdef, digest = defs.get(mtype, (None, None, None))
        if msgdef:
            conns[tid] = out.add_connection(name, mtype, msgdef=msgdef, rihs01=digest, serialization_format=fmt)
        else:
            conns[tid] = out.add_connection(name, mtype, typestore=typestore(), serialization_format=fmt)
    for tid, ts, data in db.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id"):
        if tid in conns:
            out.write(conns[tid], ts, data)
    db.close()


def _copy_mcap_records(mcap_path: Path, out: Writer) -> None:
    """Every message in the complete chunks of an MCAP file without a summary (its writer was killed)."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, Schema] = {}
    conns: dict[int, Any] = {}
    with open(mcap_path, "rb") as f:
        reader = StreamReader(f, skip_magic=False, emit_chunks=False)
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel) and rec.id not in conns:
                    sch = schemas.get(rec.schema_id)
                    msgtype = sch.name if sch is not None else TOPICS[rec.topic].msgtype
                    conns[rec.id] = out.add_connection(rec.topic, msgtype, typestore=typestore(),
                                                       serialization_format=rec.message_encoding or "cdr")
                elif isinstance(rec, Message) and rec.channel_id in conns:
                    out.write(conns[rec.channel_id], rec.log_time, rec.data)
        except (McapError, EOFError, ValueError, struct.error):
            pass  # the end of what the killed writer flushed


@dataclass
class TopicData:
    """One topic: receive times (ns), header stamps (s, NaN if none) and flattened fields."""

    topic: str
    msgtype: str
    t_ns: np.ndarray
    stamp: np.ndarray
    fields: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t_ns.size)

    def __getitem__(self, key: str):
        return self.fields[key]

    def where(self, keep: np.ndarray) -> "TopicData":
        """The messages where ``keep`` (bool, one per message) is true."""
        keep = np.asarray(keep, dtype=bool)
        idx = np.flatnonzero(keep)
        sub = {k: (v[keep] if isinstance(v, np.ndarray) and v.shape[:1] == keep.shape else [v[i] for i in idx])
               for k, v in self.fields.items()}
        return TopicData(self.topic, self.msgtype, self.t_ns[keep], self.stamp[keep], sub)


def _flatten(msg: Any, prefix: str, out: dict[str, Any]) -> None:
    slots = getattr(msg, "__dataclass_fields__", None)
    if slots is None:
        out[prefix] = msg
        return
    for name in slots:
        if name == "__msgtype__":
            continue
        value = getattr(msg, name)
        key = f"{prefix}.{name}" if prefix else name
        if hasattr(value, "__dataclass_fields__"):
            _flatten(value, key, out)
        else:
            out[key] = value


def _stack(values: list[Any]) -> Any:
    first = values[0]
    if isinstance(first, (bool, int, float, np.integer, np.floating, np.bool_)):
        return np.asarray(values)
    if isinstance(first, np.ndarray):
        if all(v.shape == first.shape for v in values):
            return np.stack(values) if values else first
        return values
    return values


def read_bag(path: Path, topics: list[str] | None = None) -> dict[str, TopicData]:
    """Load a bag (repairing it first if its writer died) into per-topic arrays."""
    path = Path(path)
    repair_bag(path)
    store = typestore()
    rows: dict[str, list[dict[str, Any]]] = {}
    times: dict[str, list[int]] = {}
    types: dict[str, str] = {}
    with Reader(path) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, t_ns, raw in reader.messages(connections=conns):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            flat: dict[str, Any] = {}
            _flatten(msg, "", flat)
            rows.setdefault(conn.topic, []).append(flat)
            times.setdefault(conn.topic, []).append(t_ns)
            types[conn.topic] = conn.msgtype
        for c in conns:
            types.setdefault(c.topic, c.msgtype)
    result: dict[str, TopicData] = {}
    for topic, msgtype in types.items():
        flat_rows = rows.get(topic, [])
        fields = {k: _stack([r[k] for r in flat_rows]) for k in (flat_rows[0] if flat_rows else {})}
        if "header.stamp.sec" in fields:
            stamp = np.asarray(fields["header.stamp.sec"], dtype=np.float64) + \
                np.asarray(fields["header.stamp.nanosec"], dtype=np.float64) * 1e-9
        elif "clock.sec" in fields:
            stamp = np.asarray(fields["clock.sec"], dtype=np.float64) + \
                np.asarray(fields["clock.nanosec"], dtype=np.float64) * 1e-9
        else:
            stamp = np.full(len(flat_rows), np.nan)
        result[topic] = TopicData(topic, msgtype, np.asarray(times.get(topic, []), dtype=np.int64), stamp, fields)
    return result


def known_topic_type(topic: str) -> str:
    if topic not in TOPICS:
        raise KeyError(f"unknown topic {topic}; known: {sorted(TOPICS)}")
    return TOPICS[topic].msgtype
