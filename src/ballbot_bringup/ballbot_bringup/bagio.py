"""rosbag2 (MCAP storage) writing and reading without ROS: the core of ``./ballbot bag``.

Built on the ``rosbags`` library. Messages travel as CDR bytes (what rclpy's raw
subscriptions deliver and ``rclpy.serialization.serialize_message`` makes), so writing
needs no per-field conversion. What a rosbag2 file needs besides the bytes is made here:

* the complete message definition of each type, in rosbag2's ``ros2msg`` encoding
  (the type's .msg text, then every nested type's text after a line of 80 ``=`` and a
  ``MSG: pkg/msg/Name`` line), read from the installed ``share/<pkg>/msg/*.msg`` files
  found through ``AMENT_PREFIX_PATH`` -- so other tools (``mcap``'s ROS 2 decoder,
  Foxglove, ``ros2 bag``) can decode our custom ``ballbot_msgs`` types;
* the type hash (RIHS01) from the installed type description ``.json``;
* a ``rosbags`` typestore (ROS 2 Jazzy) with our types registered from those same
  files, for decoding; types a bag brings that the store lacks are registered from the
  definitions embedded in the bag, so reading needs nothing installed.

Nothing here imports rclpy (``bag.py`` holds the ROS side).
"""

from __future__ import annotations

import json
import os
import re
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, \
    QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

#: rosbag2 metadata version written (Jazzy reads 8 and 9; 9 is Jazzy's own).
BAG_VERSION = 9
SEPARATOR = "=" * 80
PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
              "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring"}
#: Topics left out of "record everything" unless named (rosbag2 records them; they are
#: noise for this project's analyses).
SYSTEM_TOPICS = ("/rosout", "/parameter_events")


class BagError(RuntimeError):
    """A bag cannot be written or read as asked (the message says why)."""


class InterfaceNotFound(LookupError):
    """A message type's .msg file is in no prefix of AMENT_PREFIX_PATH."""


# --------------------------------------------------------------------- type names
def normalize_type(name: str) -> str:
    """'pkg/Name' or 'pkg/msg/Name' -> 'pkg/msg/Name'."""
    parts = name.strip().strip("/").split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3:
        return "/".join(parts)
    raise ValueError(f"not a ROS 2 message type name: {name!r} (expected pkg/msg/Name)")


def _prefixes() -> list[Path]:
    return [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def find_interface(msgtype: str, suffix: str = ".msg") -> Path:
    """The installed ``share/<pkg>/<ns>/<Name><suffix>`` of a type."""
    pkg, ns, name = normalize_type(msgtype).split("/")
    for prefix in _prefixes():
        path = prefix / "share" / pkg / ns / f"{name}{suffix}"
        if path.is_file():
            return path
    raise InterfaceNotFound(
        f"no {pkg}/{ns}/{name}{suffix} in any share/ of AMENT_PREFIX_PATH "
        f"({os.environ.get('AMENT_PREFIX_PATH', '')!r}); is package '{pkg}' installed?")


_FIELD_RE = re.compile(r"^\s*([A-Za-z][\w/]*)")


def msg_dependencies(text: str, package: str) -> list[str]:
    """Nested (non-primitive) field types of one .msg text, as 'pkg/msg/Name', in order."""
    deps: list[str] = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        match = _FIELD_RE.match(line)
        if not match:
            continue
        base = match.group(1)
        # bounded strings: string<=N / wstring<=N are matched as 'string'
        if base in PRIMITIVES:
            continue
        if base == "Header":  # legacy spelling, resolved as rosidl does
            full = "std_msgs/msg/Header"
        elif "/" in base:
            full = normalize_type(base)
        else:
            full = f"{package}/msg/{base}"
        if full not in deps:
            deps.append(full)
    return deps


_DEF_CACHE: dict[str, str] = {}
_DEF_LOCK = threading.Lock()


def message_definition(msgtype: str) -> str:
    """The complete ros2msg definition of a type (rosbag2's concatenated encoding)."""
    msgtype = normalize_type(msgtype)
    with _DEF_LOCK:
        cached = _DEF_CACHE.get(msgtype)
    if cached is not None:
        return cached
    texts: dict[str, str] = {}
    order: list[str] = []

    def visit(t: str) -> None:
        if t in texts:
            return
        text = find_interface(t).read_text(encoding="utf-8")
        texts[t] = text
        if t != msgtype:
            order.append(t)
        for dep in msg_dependencies(text, t.split("/")[0]):
            visit(dep)

    visit(msgtype)
    parts = [texts[msgtype].rstrip("\n") + "\n"]
    for dep in order:
        parts.append(f"{SEPARATOR}\nMSG: {dep}\n{texts[dep].rstrip(chr(10))}\n")
    result = "".join(parts)
    with _DEF_LOCK:
        _DEF_CACHE[msgtype] = result
    return result


def type_hash(msgtype: str) -> str | None:
    """The RIHS01 hash from the installed type description (.json), None if absent."""
    msgtype = normalize_type(msgtype)
    try:
        path = find_interface(msgtype, ".json")
    except InterfaceNotFound:
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == msgtype:
            return entry.get("hash_string")
    return None


# ---------------------------------------------------------------------- typestore
def make_typestore(types: Iterable[str] = (), packages: Iterable[str] = ("ballbot_msgs",)):
    """A ROS 2 Jazzy typestore plus ``types`` and every message of ``packages``.

    Definitions are read from the installed .msg files; a package that is not installed
    is skipped (reading a bag registers its types from the bag instead).
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    wanted = [normalize_type(t) for t in types]
    for pkg in packages:
        for prefix in _prefixes():
            msg_dir = prefix / "share" / pkg / "msg"
            if msg_dir.is_dir():
                wanted += [f"{pkg}/msg/{p.stem}" for p in sorted(msg_dir.glob("*.msg"))]
                break
    for t in wanted:
        if t not in store.fielddefs:
            register_definition(store, t, message_definition(t))
    return store


def register_definition(store, msgtype: str, msgdef: str) -> None:
    """Register a type (and nested ones the store lacks) from a ros2msg definition."""
    msgtype = normalize_type(msgtype)
    if msgtype in store.fielddefs:
        return
    types = get_types_from_msg(msgdef, msgtype)
    store.register({k: v for k, v in types.items() if k not in store.fielddefs})


# --------------------------------------------------------------------------- QoS
def make_qos(reliable: bool = True, transient_local: bool = False, depth: int = 10,
             keep_all: bool = False) -> Qos:
    """A QoS record as rosbag2 stores it in metadata (offered_qos_profiles)."""
    zero = QosTime(0, 0)
    return Qos(
        history=QosHistory.KEEP_ALL if keep_all else QosHistory.KEEP_LAST,
        depth=int(depth),
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        deadline=zero, lifespan=zero, liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero, avoid_ros_namespace_conventions=False)


def qos_is_reliable(profiles: Sequence[Qos]) -> bool:
    return not any(q.reliability == QosReliability.BEST_EFFORT for q in profiles)


def qos_is_transient_local(profiles: Sequence[Qos]) -> bool:
    return bool(profiles) and all(q.durability == QosDurability.TRANSIENT_LOCAL
                                  for q in profiles)


# ------------------------------------------------------------------------ writing
def absolute_topic(topic: str) -> str:
    return topic if topic.startswith("/") else "/" + topic


class BagWriter:
    """A rosbag2 directory (metadata.yaml + one .mcap file) being written.

    ``add_topic`` then ``write(topic, timestamp_ns, cdr_bytes)``; ``close()`` writes the
    MCAP summary and metadata.yaml. Not thread-safe: use it from one thread (the
    recorder funnels everything through its writer thread).
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"output {self.path} exists already; choose a new directory "
                           f"(bags are never overwritten)")
        if not self.path.parent.is_dir():
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections: dict[str, Any] = {}
        self.types: dict[str, str] = {}
        self.counts: dict[str, int] = {}
        self.closed = False

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] = (),
                  msgdef: str | None = None) -> None:
        topic = absolute_topic(topic)
        msgtype = normalize_type(msgtype)
        if topic in self._connections:
            if self.types[topic] != msgtype:
                raise BagError(f"topic {topic} already recorded as {self.types[topic]}, "
                               f"not {msgtype}")
            return
        if msgdef is None:
            msgdef = message_definition(msgtype)
        digest = type_hash(msgtype)
        if digest is None:  # not installed with a type description: let rosbags hash it
            store = get_typestore(Stores.ROS2_JAZZY)
            register_definition(store, msgtype, msgdef)
            digest = store.hash_rihs01(msgtype)
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, msgdef=msgdef, rihs01=digest, serialization_format="cdr",
            offered_qos_profiles=list(qos) or [make_qos()])
        self.types[topic] = msgtype
        self.counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        topic = absolute_topic(topic)
        try:
            conn = self._connections[topic]
        except KeyError:
            raise BagError(f"topic {topic} was not added to the bag") from None
        self._writer.write(conn, int(timestamp_ns), data)
        self.counts[topic] += 1

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._writer.close()
        meta = self.path / "metadata.yaml"
        # rosbags marks its bags 'ros_distro: rosbags'; these are Jazzy bags.
        text = meta.read_text(encoding="utf-8")
        meta.write_text(re.sub(r"(?m)^(\s*ros_distro:).*$", r"\1 jazzy", text), encoding="utf-8")

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ------------------------------------------------------------------------ reading
@dataclass
class TopicSummary:
    name: str
    msgtype: str
    count: int
    qos: list[Qos] = field(default_factory=list)


@dataclass
class BagInfo:
    path: Path
    storage: str
    version: int
    start_ns: int
    end_ns: int
    message_count: int
    files: list[str]
    topics: list[TopicSummary]

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9

    def topic(self, name: str) -> TopicSummary | None:
        name = absolute_topic(name)
        return next((t for t in self.topics if t.name == name), None)

    def format(self) -> str:
        from datetime import datetime, timezone

        def stamp(ns: int) -> str:
            return (datetime.fromtimestamp(ns / 1e9, tz=timezone.utc).isoformat(
                timespec="milliseconds") + f" ({ns / 1e9:.3f})")

        size = sum((self.path / f).stat().st_size for f in self.files if (self.path / f).exists())
        lines = [f"Bag:           {self.path}",
                 f"Files:         {', '.join(self.files)}",
                 f"Size:          {size / 1e6:.2f} MB",
                 f"Storage:       {self.storage} (rosbag2 metadata version {self.version})",
                 f"Duration:      {self.duration_s:.3f} s",
                 f"Start:         {stamp(self.start_ns) if self.message_count else '-'}",
                 f"End:           {stamp(self.end_ns) if self.message_count else '-'}",
                 f"Messages:      {self.message_count}",
                 f"Topics:        {len(self.topics)}"]
        width = max([len(t.name) for t in self.topics] + [5])
        twidth = max([len(t.msgtype) for t in self.topics] + [4])
        lines.append(f"  {'topic':<{width}}  {'type':<{twidth}}  {'count':>8}  qos")
        for t in sorted(self.topics, key=lambda t: t.name):
            q = ""
            if t.qos:
                q = ("reliable" if qos_is_reliable(t.qos) else "best_effort") + (
                    ", transient_local" if qos_is_transient_local(t.qos) else "")
            lines.append(f"  {t.name:<{width}}  {t.msgtype:<{twidth}}  {t.count:>8}  {q}")
        return "\n".join(lines)


def _check_bag_path(path: Path) -> Path:
    path = Path(path)
    if not path.exists():
        raise BagError(f"no bag at {path}")
    if path.is_file() and path.suffix == ".mcap" and (path.parent / "metadata.yaml").exists():
        path = path.parent
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"{path} is not a rosbag2 directory (no metadata.yaml); an unclean "
                       f"stop of the recorder leaves none")
    return path


class BagReader:
    """Read a rosbag2 directory: info, raw messages in time order, decoded messages."""

    def __init__(self, path: str | Path, typestore=None):
        self.path = _check_bag_path(Path(path))
        self._reader = Reader(self.path)
        try:
            self._reader.open()
        except Exception as exc:  # rosbags raises its own error types
            raise BagError(f"cannot open bag {self.path}: {exc}") from exc
        self._store = typestore

    # ---------------------------------------------------------------- summary
    @property
    def connections(self):
        return self._reader.connections

    def info(self) -> BagInfo:
        import yaml
        r = self._reader
        meta = yaml.safe_load((self.path / "metadata.yaml").read_text(encoding="utf-8"))
        meta = meta.get("rosbag2_bagfile_information", {})
        counts: dict[str, TopicSummary] = {}
        for c in r.connections:
            s = counts.setdefault(c.topic, TopicSummary(c.topic, c.msgtype, 0,
                                                        list(c.ext.offered_qos_profiles)))
            s.count += c.msgcount
        count = r.message_count
        return BagInfo(path=self.path, storage=meta.get("storage_identifier", "?"),
                       version=int(meta.get("version", 0)),
                       start_ns=r.start_time if count else 0,
                       end_ns=r.end_time - 1 if count else 0,
                       message_count=count,
                       files=[str(f) for f in meta.get("relative_file_paths", [])],
                       topics=list(counts.values()))

    def topic_types(self) -> dict[str, str]:
        return {c.topic: c.msgtype for c in self._reader.connections}

    # --------------------------------------------------------------- messages
    def _select(self, topics: Iterable[str] | None):
        if topics is None:
            return list(self._reader.connections)
        wanted = {absolute_topic(t) for t in topics}
        return [c for c in self._reader.connections if c.topic in wanted]

    def raw_messages(self, topics: Iterable[str] | None = None
                     ) -> Iterator[tuple[str, str, int, bytes]]:
        """(topic, msgtype, timestamp_ns, cdr_bytes) in time order."""
        conns = self._select(topics)
        if not conns:
            return
        for conn, t, data in self._reader.messages(connections=conns):
            yield conn.topic, conn.msgtype, t, data

    @property
    def typestore(self):
        if self._store is None:
            self._store = make_typestore(packages=())
        for c in self._reader.connections:
            if c.msgtype not in self._store.fielddefs:
                register_definition(self._store, c.msgtype, c.msgdef.data)
        return self._store

    def messages(self, topics: Iterable[str] | None = None
                 ) -> Iterator[tuple[str, int, Any]]:
        """(topic, timestamp_ns, decoded message) in time order (rosbags dataclasses)."""
        store = self.typestore
        for topic, msgtype, t, data in self.raw_messages(topics):
            yield topic, t, store.deserialize_cdr(data, msgtype)

    def close(self) -> None:
        self._reader.close()

    def __enter__(self) -> "BagReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def bag_info(path: str | Path) -> BagInfo:
    with BagReader(path) as reader:
        return reader.info()
