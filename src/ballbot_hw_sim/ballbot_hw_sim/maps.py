"""Nav2-format occupancy maps: a YAML description plus a PGM image. ROS-free.

YAML keys (as nav2_map_server): ``image`` (path, relative to the YAML's folder),
``resolution`` (m/cell), ``origin`` ([x, y, yaw] of the lower-left pixel's corner in
the map frame), ``negate`` (0/1), ``occupied_thresh``, ``free_thresh`` (0..1) and
optionally ``mode`` (``trinary`` default, ``scale``, ``raw``). Beyond nav2's keys (which
nav2 ignores): ``incline`` (rad, 0 to 5 deg) and ``incline_direction`` (rad, map frame,
the direction in which the floor rises), for a map drawn on a ramp (``floor.py``). Pixel interpretation
(nav2 ``loadMapFromFile``): occupancy p = (maxval - v) / maxval (v / maxval with
negate); trinary: p > occupied_thresh -> 100, p < free_thresh -> 0, else -1 (unknown);
scale: the same thresholds with linear values in between; raw: v itself (0..100, else
-1). The PGM's first row is the top of the map; ``OccupancyMap.data`` is stored
bottom row first, as nav_msgs/OccupancyGrid (row-major, cell (0, 0) at the origin).

Every problem with a file raises ``MapError`` naming the file and the problem.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

__all__ = ["MapError", "OccupancyMap", "load_map", "read_pgm", "write_pgm", "write_map",
           "resolve_map_path", "maps_dir", "MAP_NAMES"]

MAP_NAMES = ("lab", "empty", "corridor", "lab_ramp")


class MapError(ValueError):
    """A map YAML or image is missing or malformed; the text names file and problem."""


@dataclass
class OccupancyMap:
    """An occupancy grid: ``data`` (height, width) int8 in {-1, 0..100}, row 0 at the bottom."""
    data: np.ndarray
    resolution: float
    origin: tuple[float, float, float]
    source: str = ""
    incline: float = 0.0                 # rad, the floor's (map YAML ``incline``)
    incline_direction: float = 0.0       # rad, map frame, the direction it rises

    @property
    def width(self) -> int:
        return int(self.data.shape[1])

    @property
    def height(self) -> int:
        return int(self.data.shape[0])

    @property
    def size(self) -> tuple[float, float]:
        """(width, height) in m."""
        return self.width * self.resolution, self.height * self.resolution

    def occupied(self, threshold: int = 50) -> np.ndarray:
        """Boolean (height, width): cells at or above ``threshold`` occupancy."""
        return self.data >= threshold

    def world_to_cell(self, x, y):
        """(col, row) float cell coordinates of map-frame points."""
        ox, oy, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = np.asarray(x, float) - ox, np.asarray(y, float) - oy
        return (c * dx + s * dy) / self.resolution, (-s * dx + c * dy) / self.resolution

    def is_occupied_at(self, x: float, y: float) -> bool:
        col, row = self.world_to_cell(x, y)
        i, j = int(math.floor(row)), int(math.floor(col))
        if 0 <= i < self.height and 0 <= j < self.width:
            return bool(self.data[i, j] >= 50)
        return False


def maps_dir() -> Path:
    """The package's ``maps/`` folder (source tree first, then the share directory)."""
    here = Path(__file__).resolve().parent.parent / "maps"
    if here.is_dir():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory("ballbot_hw_sim")) / "maps"
    except Exception:  # not installed: report the source path
        return here


def resolve_map_path(name_or_path: str) -> Path:
    """A map name (``lab``, ``empty``, ``corridor``, ``lab_ramp`` (the lab on a 4 deg ramp)
    or any ``maps/<name>.yaml``) or a YAML path."""
    if not isinstance(name_or_path, str) or not name_or_path.strip():
        raise MapError("map: empty map name or path")
    text = name_or_path.strip()
    if os.sep in text or text.endswith((".yaml", ".yml")):
        path = Path(text).expanduser()
        if not path.is_file():
            raise MapError(f"map file {str(path)!r}: no such file")
        return path
    path = maps_dir() / f"{text}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in maps_dir().glob("*.yaml"))
        raise MapError(f"map {text!r}: not a file and not a map of ballbot_hw_sim "
                       f"(known: {known}; looked for {path})")
    return path


def _number(doc: dict, key: str, where: str, low=None, high=None) -> float:
    if key not in doc:
        raise MapError(f"{where}: missing key '{key}'")
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MapError(f"{where}: '{key}' must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise MapError(f"{where}: '{key}' must be finite, got {value!r}")
    if low is not None and value < low or high is not None and value > high:
        raise MapError(f"{where}: '{key}' = {value} outside [{low}, {high}]")
    return value


def load_map(name_or_path: str) -> OccupancyMap:
    """Load and validate a Nav2 map (name or YAML path); raise MapError on any problem."""
    path = resolve_map_path(name_or_path)
    where = f"map file {str(path)!r}"
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise MapError(f"{where}: not valid YAML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError(f"{where}: cannot read ({exc})") from None
    if not isinstance(doc, dict):
        raise MapError(f"{where}: expected a mapping with image, resolution, origin, ...")
    image = doc.get("image")
    if not isinstance(image, str) or not image:
        raise MapError(f"{where}: missing or invalid key 'image' (a PGM file name)")
    resolution = _number(doc, "resolution", where)
    if resolution <= 0.0:
        raise MapError(f"{where}: 'resolution' must be > 0, got {resolution}")
    origin = doc.get("origin")
    if (not isinstance(origin, (list, tuple)) or len(origin) != 3
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                   for v in origin)):
        raise MapError(f"{where}: 'origin' must be a list of three finite numbers [x, y, yaw], "
                       f"got {origin!r}")
    negate = doc.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise MapError(f"{where}: 'negate' must be 0 or 1, got {negate!r}")
    occ = _number(doc, "occupied_thresh", where, 0.0, 1.0)
    free = _number(doc, "free_thresh", where, 0.0, 1.0)
    if free >= occ:
        raise MapError(f"{where}: 'free_thresh' ({free}) must be below 'occupied_thresh' ({occ})")
    mode = doc.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise MapError(f"{where}: 'mode' must be trinary, scale or raw, got {mode!r}")
    incline = _number(doc, "incline", where, 0.0, math.radians(5.0) + 1e-12) \
        if "incline" in doc else 0.0
    direction = _number(doc, "incline_direction", where) if "incline_direction" in doc else 0.0
    image_path = Path(image) if os.path.isabs(image) else path.parent / image
    pixels, maxval = read_pgm(image_path)
    data = _interpret(pixels, maxval, bool(negate), occ, free, mode)
    return OccupancyMap(data=np.ascontiguousarray(data[::-1]), resolution=resolution,
                        origin=(float(origin[0]), float(origin[1]), float(origin[2])),
                        source=str(path), incline=incline, incline_direction=direction)


def _interpret(pixels, maxval, negate, occ, free, mode) -> np.ndarray:
    v = pixels.astype(float)
    if mode == "raw":
        out = np.where((pixels >= 0) & (pixels <= 100), pixels, -1)
        return out.astype(np.int8)
    p = v / maxval if negate else (maxval - v) / maxval
    out = np.full(pixels.shape, -1, dtype=np.int8)
    out[p > occ] = 100
    out[p < free] = 0
    if mode == "scale":
        mid = (p >= free) & (p <= occ)
        out[mid] = np.round(99.0 * (p[mid] - free) / (occ - free)).astype(np.int8)
    return out


def _pgm_tokens(raw: bytes, where: str, count: int):
    """The first ``count`` whitespace-separated header tokens (comments skipped), end offset."""
    tokens, pos, n = [], 0, len(raw)
    while len(tokens) < count:
        while pos < n and raw[pos:pos + 1].isspace():
            pos += 1
        if pos < n and raw[pos:pos + 1] == b"#":
            while pos < n and raw[pos:pos + 1] not in (b"\n", b"\r"):
                pos += 1
            continue
        start = pos
        while pos < n and not raw[pos:pos + 1].isspace() and raw[pos:pos + 1] != b"#":
            pos += 1
        if start == pos:
            raise MapError(f"{where}: truncated PGM header")
        tokens.append(raw[start:pos])
    return tokens, pos


def read_pgm(path) -> tuple[np.ndarray, int]:
    """(pixels (rows, cols) int array, maxval) of a binary (P5) or ASCII (P2) PGM."""
    path = Path(path)
    where = f"map image {str(path)!r}"
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise MapError(f"{where}: cannot read ({exc.strerror or exc})") from None
    if raw[:2] not in (b"P5", b"P2"):
        raise MapError(f"{where}: not a PGM image (magic {raw[:2]!r}, expected P5 or P2)")
    tokens, pos = _pgm_tokens(raw, where, 4)
    try:
        width, height, maxval = (int(t) for t in tokens[1:4])
    except ValueError:
        raise MapError(f"{where}: malformed PGM header {b' '.join(tokens)!r}") from None
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise MapError(f"{where}: invalid PGM size {width}x{height} or maxval {maxval}")
    if raw[:2] == b"P5":
        pos += 1  # the single whitespace byte after maxval
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype("u1")
        need = width * height * dtype.itemsize
        body = raw[pos:pos + need]
        if len(body) < need:
            raise MapError(f"{where}: truncated pixel data ({len(body)} of {need} bytes)")
        pixels = np.frombuffer(body, dtype=dtype).reshape(height, width).astype(np.int32)
    else:
        try:
            values = np.array([int(t) for t in raw[pos:].split()], dtype=np.int64)
        except ValueError:
            raise MapError(f"{where}: non-integer pixel value in ASCII PGM") from None
        if values.size < width * height:
            raise MapError(f"{where}: truncated pixel data ({values.size} of {width * height} values)")
        pixels = values[: width * height].reshape(height, width).astype(np.int32)
    if pixels.max(initial=0) > maxval:
        raise MapError(f"{where}: pixel value above maxval {maxval}")
    return pixels, maxval


def write_pgm(path, pixels: np.ndarray) -> None:
    """Write an 8-bit binary PGM (pixels (rows, cols), first row = top of the image)."""
    pixels = np.asarray(pixels)
    if pixels.ndim != 2 or pixels.min() < 0 or pixels.max() > 255:
        raise ValueError("write_pgm: expected a 2-D array of values in 0..255")
    header = f"P5\n{pixels.shape[1]} {pixels.shape[0]}\n255\n".encode()
    Path(path).write_bytes(header + pixels.astype(np.uint8).tobytes())


def write_map(yaml_path, occupied: np.ndarray, resolution: float,
              origin: tuple[float, float, float], unknown: np.ndarray | None = None) -> None:
    """Write ``<name>.yaml`` + ``<name>.pgm`` from a boolean grid (row 0 at the bottom).

    Pixels: 0 occupied, 254 free, 205 unknown (the usual map_saver values); trinary
    mode, occupied_thresh 0.65, free_thresh 0.196.
    """
    yaml_path = Path(yaml_path)
    occupied = np.asarray(occupied, bool)
    pixels = np.full(occupied.shape, 254, dtype=np.uint8)
    if unknown is not None:
        pixels[np.asarray(unknown, bool)] = 205
    pixels[occupied] = 0
    pgm = yaml_path.with_suffix(".pgm")
    write_pgm(pgm, pixels[::-1])
    doc = {"image": pgm.name, "mode": "trinary", "resolution": float(resolution),
           "origin": [float(v) for v in origin], "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196}
    yaml_path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
