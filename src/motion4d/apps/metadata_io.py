"""Motion descriptions on disk: JSON (with its JSON schema) and MPEG-7-style XML.

`write_description` chooses the format by the suffix (``.json`` or ``.xml``) and
writes atomically; `read_description` reads either back into the same
`motion4d.apps.metadata.VideoDescription`, checking the JSON form against
`DESCRIPTION_SCHEMA` (JSON Schema draft 2020-12, validated with the
``jsonschema`` package) and refusing other format versions. The XML uses the
element names of the MPEG-7 visual motion descriptors (ISO/IEC 15938-3):
``Mpeg7`` / ``Video`` / ``MovingRegion`` with ``MediaTime`` (``MediaTimePoint``,
``MediaIncrDuration``, in frames), ``ParametricMotion`` (attribute
``motionModel`` "affine" or "perspective", ``Parameters``), ``MotionTrajectory``
(``CoordDef units="pixel"``, ``Params`` with ``KeyTimePoint`` and one
``InterpolationFunctions`` per dimension: centroid x, y and box x0, y0, x1, y1)
and ``MotionActivity`` (``Intensity``, ``DominantDirection``).
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
from pathlib import Path

from motion4d.apps.metadata import MotionInterval, SegmentDescription, VideoDescription
from motion4d.io.atomic import atomic_path

__all__ = [
    "DESCRIPTION_SCHEMA",
    "DESCRIPTION_VERSION",
    "description_from_dict",
    "description_from_xml",
    "description_to_dict",
    "description_to_xml",
    "read_description",
    "validate_description",
    "write_description",
]

DESCRIPTION_VERSION = 1
_NS = "urn:mpeg:mpeg7:schema:2001"
_DIMS = ("x", "y", "x0", "y0", "x1", "y1")

_NUMBERS = {"type": "array", "items": {"type": "number"}}
DESCRIPTION_SCHEMA: dict = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "motion4d motion description (MPEG-7 style)",
    "type": "object",
    "required": ["version", "width", "height", "numFrames", "fps", "segments"],
    "additionalProperties": False,
    "properties": {
        "version": {"const": DESCRIPTION_VERSION},
        "width": {"type": "integer", "minimum": 1},
        "height": {"type": "integer", "minimum": 1},
        "numFrames": {"type": "integer", "minimum": 2},
        "fps": {"type": "number", "exclusiveMinimum": 0},
        "segments": {
            "type": "array",
            "items": {
                "type": "object",
                "required": [
                    "id",
                    "background",
                    "ParametricMotion",
                    "MotionTrajectory",
                    "MotionActivity",
                ],
                "additionalProperties": False,
                "properties": {
                    "id": {"type": "integer", "minimum": 0},
                    "background": {"type": "boolean"},
                    "ParametricMotion": {
                        "type": "array",
                        "items": {
                            "type": "object",
                            "required": ["start", "affine", "perspective"],
                            "additionalProperties": False,
                            "properties": {
                                "start": {"type": "integer", "minimum": 0},
                                "affine": {**_NUMBERS, "minItems": 6, "maxItems": 6},
                                "perspective": {
                                    "oneOf": [
                                        {"type": "null"},
                                        {**_NUMBERS, "minItems": 8, "maxItems": 8},
                                    ]
                                },
                            },
                        },
                    },
                    "MotionTrajectory": {
                        "type": "object",
                        "required": ["frames", "centroids", "boxes"],
                        "additionalProperties": False,
                        "properties": {
                            "frames": {"type": "array", "items": {"type": "integer"}},
                            "centroids": {
                                "type": "array",
                                "items": {**_NUMBERS, "minItems": 2, "maxItems": 2},
                            },
                            "boxes": {
                                "type": "array",
                                "items": {**_NUMBERS, "minItems": 4, "maxItems": 4},
                            },
                        },
                    },
                    "MotionActivity": {
                        "type": "object",
                        "required": ["intensity", "activity", "dominantDirection"],
                        "additionalProperties": False,
                        "properties": {
                            "intensity": {"type": "integer", "minimum": 1, "maximum": 5},
                            "activity": {"type": "number", "minimum": 0},
                            "dominantDirection": {"type": "integer", "minimum": 0, "maximum": 7},
                        },
                    },
                },
            },
        },
    },
}


def description_to_dict(desc: VideoDescription) -> dict:
    """The JSON form of a description (see `DESCRIPTION_SCHEMA`)."""
    segments = []
    for s in desc.segments:
        segments.append(
            {
                "id": s.id,
                "background": s.background,
                "ParametricMotion": [
                    {
                        "start": iv.start,
                        "affine": list(iv.affine),
                        "perspective": None if iv.perspective is None else list(iv.perspective),
                    }
                    for iv in s.motion
                ],
                "MotionTrajectory": {
                    "frames": list(s.frames),
                    "centroids": [list(c) for c in s.centroids],
                    "boxes": [list(b) for b in s.boxes],
                },
                "MotionActivity": {
                    "intensity": s.intensity,
                    "activity": s.activity,
                    "dominantDirection": s.dominant_direction,
                },
            }
        )
    return {
        "version": DESCRIPTION_VERSION,
        "width": desc.width,
        "height": desc.height,
        "numFrames": desc.num_frames,
        "fps": desc.fps,
        "segments": segments,
    }


def validate_description(data: dict) -> None:
    """Check a JSON description against `DESCRIPTION_SCHEMA`.

    Raises
    ------
    ValueError
        Another format version, or the first schema violation (one line).
    ImportError
        When the ``jsonschema`` package is missing.
    """
    try:
        import jsonschema
    except ImportError as err:
        raise ImportError(
            "validating motion descriptions requires jsonschema: pip install 'motion4d[apps]'"
        ) from err
    if isinstance(data, dict) and data.get("version") != DESCRIPTION_VERSION:
        raise ValueError(
            f"description format version {data.get('version')!r} is not supported; this "
            f"motion4d reads version {DESCRIPTION_VERSION}"
        )
    try:
        jsonschema.validate(data, DESCRIPTION_SCHEMA)
    except jsonschema.ValidationError as err:
        where = "/".join(str(p) for p in err.absolute_path) or "the top level"
        raise ValueError(f"invalid description at {where}: {err.message}") from None


def description_from_dict(data: dict) -> VideoDescription:
    """Validate and convert the JSON form back to a `VideoDescription`."""
    validate_description(data)
    segments = []
    for s in data["segments"]:
        traj, act = s["MotionTrajectory"], s["MotionActivity"]
        if not len(traj["frames"]) == len(traj["centroids"]) == len(traj["boxes"]):
            raise ValueError(f"segment {s['id']}: trajectory lists of different lengths")
        segments.append(
            SegmentDescription(
                s["id"],
                s["background"],
                tuple(traj["frames"]),
                tuple(tuple(float(v) for v in c) for c in traj["centroids"]),
                tuple(tuple(float(v) for v in b) for b in traj["boxes"]),
                tuple(
                    MotionInterval(
                        m["start"],
                        tuple(float(v) for v in m["affine"]),
                        None if m["perspective"] is None else tuple(map(float, m["perspective"])),
                    )
                    for m in s["ParametricMotion"]
                ),
                act["intensity"],
                float(act["activity"]),
                act["dominantDirection"],
            )
        )
    return VideoDescription(
        data["width"], data["height"], data["numFrames"], float(data["fps"]), tuple(segments)
    )


def _text(parent: ET.Element, tag: str, value: object, **attrib: str) -> ET.Element:
    el = ET.SubElement(parent, tag, attrib)
    el.text = value if isinstance(value, str) else repr(value)
    return el


def _floats(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _media_time(parent: ET.Element, start: int, duration: int) -> None:
    mt = ET.SubElement(parent, "MediaTime")
    _text(mt, "MediaTimePoint", str(start))
    _text(mt, "MediaIncrDuration", str(duration), mediaTimeUnit="frame")


def description_to_xml(desc: VideoDescription) -> bytes:
    """The MPEG-7-style XML form of a description (UTF-8 bytes)."""
    root = ET.Element("Mpeg7", {"xmlns": _NS, "version": str(DESCRIPTION_VERSION)})
    video = ET.SubElement(
        root,
        "Video",
        {"width": str(desc.width), "height": str(desc.height), "frameRate": repr(desc.fps)},
    )
    _media_time(video, 0, desc.num_frames)
    for s in desc.segments:
        reg = ET.SubElement(
            video, "MovingRegion", {"id": str(s.id), "background": str(s.background).lower()}
        )
        first = s.frames[0] if s.frames else 0
        _media_time(reg, first, (s.frames[-1] - first + 1) if s.frames else 0)
        for iv in s.motion:
            for model, params in (("affine", iv.affine), ("perspective", iv.perspective)):
                if params is None:
                    continue
                pm = ET.SubElement(reg, "ParametricMotion", {"motionModel": model})
                _media_time(pm, iv.start, 1)
                _text(pm, "Parameters", _floats(params))
        traj = ET.SubElement(reg, "MotionTrajectory")
        ET.SubElement(traj, "CoordDef", {"units": "pixel"})
        params = ET.SubElement(traj, "Params")
        _text(params, "KeyTimePoint", " ".join(str(f) for f in s.frames))
        columns = [[c[0] for c in s.centroids], [c[1] for c in s.centroids]]
        columns += [[b[k] for b in s.boxes] for k in range(4)]
        for dim, col in zip(_DIMS, columns, strict=True):
            _text(params, "InterpolationFunctions", _floats(col), dimension=dim)
        act = ET.SubElement(reg, "MotionActivity")
        _text(act, "Intensity", str(s.intensity))
        _text(act, "DominantDirection", str(s.dominant_direction))
        _text(act, "Activity", repr(s.activity))
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def _find(el: ET.Element, tag: str) -> ET.Element:
    child = el.find(f"{{{_NS}}}{tag}")
    if child is None:
        raise ValueError(f"invalid description: <{el.tag.split('}')[-1]}> has no <{tag}>")
    return child


def _parse_floats(text: str | None) -> list[float]:
    return [float(v) for v in (text or "").split()]


def description_from_xml(data: bytes) -> VideoDescription:
    """Parse the XML form back (structure checked, then validated as JSON)."""
    try:
        root = ET.fromstring(data)
    except ET.ParseError as err:
        raise ValueError(f"description is not well-formed XML: {err}") from None
    if root.tag != f"{{{_NS}}}Mpeg7":
        raise ValueError(f"description root must be <Mpeg7 xmlns={_NS!r}>; got {root.tag!r}")
    try:
        version = int(root.get("version", "0"))
        video = _find(root, "Video")
        segments = []
        for reg in video.findall(f"{{{_NS}}}MovingRegion"):
            motion: dict[int, dict] = {}
            for pm in reg.findall(f"{{{_NS}}}ParametricMotion"):
                start = int(_find(_find(pm, "MediaTime"), "MediaTimePoint").text)
                entry = motion.setdefault(start, {"start": start, "perspective": None})
                entry[pm.get("motionModel", "")] = _parse_floats(_find(pm, "Parameters").text)
            params = _find(_find(reg, "MotionTrajectory"), "Params")
            frames = [int(v) for v in (_find(params, "KeyTimePoint").text or "").split()]
            cols = {
                f.get("dimension"): _parse_floats(f.text)
                for f in params.findall(f"{{{_NS}}}InterpolationFunctions")
            }
            act = _find(reg, "MotionActivity")
            segments.append(
                {
                    "id": int(reg.get("id")),
                    "background": reg.get("background") == "true",
                    "ParametricMotion": [motion[k] for k in sorted(motion)],
                    "MotionTrajectory": {
                        "frames": frames,
                        "centroids": [list(c) for c in zip(cols["x"], cols["y"], strict=True)],
                        "boxes": [
                            list(b)
                            for b in zip(
                                cols["x0"], cols["y0"], cols["x1"], cols["y1"], strict=True
                            )
                        ],
                    },
                    "MotionActivity": {
                        "intensity": int(_find(act, "Intensity").text),
                        "activity": float(_find(act, "Activity").text),
                        "dominantDirection": int(_find(act, "DominantDirection").text),
                    },
                }
            )
        data_dict = {
            "version": version,
            "width": int(video.get("width")),
            "height": int(video.get("height")),
            "numFrames": int(_find(_find(video, "MediaTime"), "MediaIncrDuration").text),
            "fps": float(video.get("frameRate")),
            "segments": segments,
        }
    except (TypeError, KeyError) as err:
        raise ValueError(f"invalid description: missing or malformed {err}") from None
    return description_from_dict(data_dict)


def _format(path: str | os.PathLike[str]) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in (".json", ".xml"):
        raise ValueError(f"description path must end in .json or .xml; got {str(path)!r}")
    return suffix[1:]


def write_description(desc: VideoDescription, path: str | os.PathLike[str]) -> Path:
    """Write a description as JSON or XML (by the suffix), atomically; returns the path."""
    fmt = _format(path)
    data = description_to_dict(desc)
    validate_description(data)
    blob = (
        (json.dumps(data, indent=1) + "\n").encode() if fmt == "json" else description_to_xml(desc)
    )
    with atomic_path(path, "description") as tmp:
        tmp.write_bytes(blob)
    return Path(path)


def read_description(path: str | os.PathLike[str]) -> VideoDescription:
    """Read a JSON or XML description (validated; other versions refused)."""
    fmt = _format(path)
    blob = Path(path).read_bytes()
    if fmt == "xml":
        return description_from_xml(blob)
    try:
        data = json.loads(blob)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{str(path)!r} is not valid JSON: {err}") from None
    return description_from_dict(data)
