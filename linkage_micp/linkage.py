"""The linkage model: a motor on a crank, fixed pivots and movable nodes, and its JSON form.

A :class:`Linkage` is the library's one description of a mechanism. Every solver answer is turned
into one, every picture is drawn from one, and it reads and writes the interchange format
``linkage-micp/1`` of ``shared/linkage-format.md`` exactly:

- ``motor``: at crank angle ``t`` the motor node is at
  ``center + radius * (cos(phase + direction*t), sin(phase + direction*t))``;
- ``nodes``: listed so that each movable node's two parents come before it; a movable node keeps
  the ``orientation`` (sign of ``cross(P1 - N, P2 - N)``) of its circle intersection.

Fields the format does not define are kept in ``extra`` and written back unchanged.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .errors import LinkageFormatError
from .outputs import atomic_path, read_input

__all__ = ["FORMAT", "MOTOR", "FIXED", "MOVABLE", "KINDS", "Motor", "Node", "Linkage"]

FORMAT = "linkage-micp/1"
MOTOR, FIXED, MOVABLE = "motor", "fixed", "movable"
KINDS = (MOTOR, FIXED, MOVABLE)

Point = tuple[float, float]


def _finite(value: Any, where: str) -> float:
    """``value`` as a finite float, or a LinkageFormatError naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        raise LinkageFormatError(f"{where} must be a number, got {value!r}")
    try:
        number = float(value)
    except OverflowError:
        raise LinkageFormatError(f"{where} must be finite, got an integer too large for a float") from None
    if not math.isfinite(number):
        raise LinkageFormatError(f"{where} must be finite, got {value!r}")
    return number


def _point(value: Any, where: str) -> Point:
    """``value`` as a pair of finite floats."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) or len(value) != 2:
        raise LinkageFormatError(f"{where} must be a pair [x, y] of numbers, got {value!r}")
    return (_finite(value[0], where), _finite(value[1], where))


def _sign(value: Any, where: str) -> int:
    """``value`` as +1 or -1 (orientation, direction)."""
    if isinstance(value, bool) or value not in (1, -1):
        raise LinkageFormatError(f"{where} must be 1 or -1, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class Motor:
    """The crank: the motor node turns on a circle around ``center`` (not itself a node)."""

    center: Point
    radius: float
    phase: float = 0.0
    direction: int = 1
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _point(self.center, "motor: field 'center'"))
        radius = _finite(self.radius, "motor: field 'radius'")
        if radius <= 0:
            raise LinkageFormatError(f"motor: field 'radius' must be positive, got {radius!r}")
        object.__setattr__(self, "radius", radius)
        object.__setattr__(self, "phase", _finite(self.phase, "motor: field 'phase'"))
        object.__setattr__(self, "direction", _sign(self.direction, "motor: field 'direction'"))

    def position(self, t: ArrayLike) -> np.ndarray:
        """Motor-node positions ``(n, 2)`` at crank angles ``t`` (format page, ``motor``)."""
        angle = self.phase + self.direction * np.atleast_1d(np.asarray(t, dtype=float))
        return np.asarray(self.center) + self.radius * np.stack([np.cos(angle), np.sin(angle)], axis=-1)

    def to_dict(self) -> dict[str, Any]:
        return {
            "center": list(self.center),
            "radius": self.radius,
            "phase": self.phase,
            "direction": self.direction,
            **self.extra,
        }

    @classmethod
    def from_dict(cls, doc: Any) -> Motor:
        if not isinstance(doc, Mapping):
            raise LinkageFormatError(f"field 'motor' must be an object, got {doc!r}")
        for key in ("center", "radius"):
            if key not in doc:
                raise LinkageFormatError(f"motor: field {key!r} is missing")
        known = {"center", "radius", "phase", "direction"}
        return cls(
            center=doc["center"],
            radius=doc["radius"],
            phase=doc.get("phase", 0.0),
            direction=doc.get("direction", 1),
            extra={k: v for k, v in doc.items() if k not in known},
        )


@dataclass(frozen=True)
class Node:
    """One node: the motor node, a fixed pivot (``position``) or a movable node (two rods)."""

    id: str
    kind: str
    position: Point | None = None
    parents: tuple[str, str] | None = None
    lengths: tuple[float, float] | None = None
    orientation: int | None = None
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not self.id:
            raise LinkageFormatError(f"node id must be a non-empty string, got {self.id!r}")
        where = f"node {self.id!r}"
        if self.kind not in KINDS:
            raise LinkageFormatError(f"{where}: field 'kind' must be one of {KINDS}, got {self.kind!r}")
        present = {
            name: getattr(self, name) is not None
            for name in ("position", "parents", "lengths", "orientation")
        }
        wanted = {MOTOR: set(), FIXED: {"position"}, MOVABLE: {"parents", "lengths", "orientation"}}[self.kind]
        for name, has in present.items():
            if has and name not in wanted:
                raise LinkageFormatError(f"{where}: a {self.kind} node has no field {name!r}")
            if not has and name in wanted:
                raise LinkageFormatError(f"{where}: field {name!r} is missing (required for a {self.kind} node)")
        if self.kind == FIXED:
            object.__setattr__(self, "position", _point(self.position, f"{where}: field 'position'"))
        if self.kind == MOVABLE:
            self._check_rods(where)

    def _check_rods(self, where: str) -> None:
        parents, lengths = self.parents, self.lengths
        if isinstance(parents, str) or not isinstance(parents, Sequence) or len(parents) != 2:
            raise LinkageFormatError(f"{where}: field 'parents' must list two node ids, got {parents!r}")
        if not all(isinstance(p, str) for p in parents):
            raise LinkageFormatError(f"{where}: field 'parents' must hold node ids (strings), got {parents!r}")
        if parents[0] == parents[1]:
            raise LinkageFormatError(f"{where}: field 'parents' must name two distinct nodes, got {list(parents)}")
        if self.id in parents:
            raise LinkageFormatError(f"{where}: field 'parents' names the node itself")
        if isinstance(lengths, str) or not isinstance(lengths, (Sequence, np.ndarray)) or len(lengths) != 2:
            raise LinkageFormatError(f"{where}: field 'lengths' must hold two numbers, got {lengths!r}")
        checked = tuple(_finite(v, f"{where}: field 'lengths'") for v in lengths)
        if min(checked) <= 0:
            raise LinkageFormatError(f"{where}: field 'lengths' must be positive, got {list(checked)}")
        object.__setattr__(self, "parents", (parents[0], parents[1]))
        object.__setattr__(self, "lengths", checked)
        object.__setattr__(self, "orientation", _sign(self.orientation, f"{where}: field 'orientation'"))

    def to_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = {"id": self.id, "kind": self.kind}
        if self.kind == FIXED:
            doc["position"] = list(self.position)  # type: ignore[arg-type]
        if self.kind == MOVABLE:
            doc["parents"] = list(self.parents)  # type: ignore[arg-type]
            doc["lengths"] = list(self.lengths)  # type: ignore[arg-type]
            doc["orientation"] = self.orientation
        doc.update(self.extra)
        return doc

    @classmethod
    def from_dict(cls, doc: Any, number: int) -> Node:
        if not isinstance(doc, Mapping):
            raise LinkageFormatError(f"nodes[{number}] must be an object, got {doc!r}")
        for key in ("id", "kind"):
            if key not in doc:
                raise LinkageFormatError(f"nodes[{number}]: field {key!r} is missing")
        known = {"id", "kind", "position", "parents", "lengths", "orientation"}
        return cls(
            id=doc["id"],
            kind=doc["kind"],
            position=doc.get("position"),
            parents=doc.get("parents"),
            lengths=doc.get("lengths"),
            orientation=doc.get("orientation"),
            extra={k: v for k, v in doc.items() if k not in known},
        )


@dataclass(frozen=True)
class Linkage:
    """A planar linkage driven by one motor; see the module docstring for the conventions."""

    motor: Motor
    nodes: tuple[Node, ...]
    end_effector: str
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "nodes", tuple(self.nodes))
        seen: dict[str, int] = {}
        for number, node in enumerate(self.nodes):
            if node.id in seen:
                raise LinkageFormatError(f"node {node.id!r}: id is used twice (nodes[{seen[node.id]}] and nodes[{number}])")
            for parent in node.parents or ():
                if parent not in seen:
                    where = "comes after it" if any(n.id == parent for n in self.nodes) else "does not exist"
                    raise LinkageFormatError(
                        f"node {node.id!r}: parent {parent!r} {where}; list every parent before its child"
                    )
            seen[node.id] = number
        motors = [n.id for n in self.nodes if n.kind == MOTOR]
        if len(motors) != 1:
            raise LinkageFormatError(f"a linkage has exactly one node of kind 'motor', found {len(motors)}: {motors}")
        if self.end_effector not in seen:
            raise LinkageFormatError(f"field 'end_effector' names {self.end_effector!r}, which is not a node id")

    # -- structure -------------------------------------------------------------------------
    @cached_property
    def _index(self) -> dict[str, int]:
        return {node.id: i for i, node in enumerate(self.nodes)}

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(node.id for node in self.nodes)

    def index(self, node_id: str) -> int:
        """Position of ``node_id`` in ``nodes``."""
        try:
            return self._index[node_id]
        except KeyError:
            raise LinkageFormatError(f"no node with id {node_id!r}; ids are {list(self.ids)}") from None

    def node(self, node_id: str) -> Node:
        return self.nodes[self.index(node_id)]

    @property
    def end_effector_index(self) -> int:
        return self.index(self.end_effector)

    @property
    def motor_index(self) -> int:
        return next(i for i, node in enumerate(self.nodes) if node.kind == MOTOR)

    @cached_property
    def parent_indices(self) -> tuple[tuple[int, int] | None, ...]:
        """Per node, the indices of its two parents (``None`` for motor and fixed nodes)."""
        return tuple(
            (self._index[n.parents[0]], self._index[n.parents[1]]) if n.parents else None for n in self.nodes
        )

    @property
    def rods(self) -> tuple[tuple[int, int], ...]:
        """Every rod as ``(parent_index, child_index)``; the crank rod is not listed."""
        return tuple((p, child) for child, pair in enumerate(self.parent_indices) if pair for p in pair)

    # -- geometry ----------------------------------------------------------------------------
    def transformed(self, scale: float, offset: ArrayLike = (0.0, 0.0)) -> Linkage:
        """The same mechanism under the similarity ``p -> scale * p + offset`` (``scale > 0``)."""
        scale = _finite(scale, "transformed: scale")
        if scale <= 0:
            raise LinkageFormatError(f"transformed: scale must be positive, got {scale}")
        off = np.asarray(offset, dtype=float)

        def move(p: Point) -> Point:
            q = scale * np.asarray(p) + off
            return (float(q[0]), float(q[1]))

        nodes = tuple(
            replace(
                n,
                position=move(n.position) if n.position is not None else None,
                lengths=(scale * n.lengths[0], scale * n.lengths[1]) if n.lengths is not None else None,
            )
            for n in self.nodes
        )
        motor = replace(self.motor, center=move(self.motor.center), radius=scale * self.motor.radius)
        return replace(self, motor=motor, nodes=nodes)

    @classmethod
    def from_pose(
        cls,
        center: ArrayLike,
        direction: int,
        pose: ArrayLike,
        kinds: Sequence[str],
        parents: Sequence[tuple[int, int] | None],
        end_effector: int = -1,
        ids: Sequence[str] | None = None,
    ) -> Linkage:
        """A linkage from the positions ``pose`` ``(K, 2)`` of all its nodes at crank angle 0.

        The motor radius and phase come from the motor node's offset from ``center``; rod
        lengths are the pose's distances; each orientation is the sign of
        ``cross(P1 - N, P2 - N)`` at the pose (``+1`` for an exactly singular pose;
        :func:`linkage_micp.kinematics.orientation`).
        """
        from .kinematics.core import orientation, rod   # kinematics simulates Linkage: imported here

        pose = np.asarray(pose, dtype=float)
        count = len(kinds)
        if pose.shape != (count, 2) or len(parents) != count:
            raise LinkageFormatError(
                f"from_pose: pose must be ({count}, 2) and parents hold {count} entries, "
                f"got pose {pose.shape} and {len(parents)} parents"
            )
        names = list(ids) if ids is not None else [f"n{i + 1}" for i in range(count)]
        c = np.asarray(center, dtype=float)
        nodes = []
        motor = None
        for i, kind in enumerate(kinds):
            if kind == MOTOR:
                arm = pose[i] - c
                motor = Motor(center=(c[0], c[1]), radius=float(np.hypot(*arm)),
                              phase=float(np.arctan2(arm[1], arm[0])), direction=direction)
                nodes.append(Node(names[i], MOTOR))
            elif kind == FIXED:
                nodes.append(Node(names[i], FIXED, position=(pose[i, 0], pose[i, 1])))
            else:
                if parents[i] is None:
                    raise LinkageFormatError(f"from_pose: movable node {names[i]!r} needs two parents")
                p1, p2 = parents[i]
                nodes.append(Node(names[i], MOVABLE, parents=(names[p1], names[p2]),
                                  lengths=(float(rod(pose[p1], pose[i])[0]), float(rod(pose[p2], pose[i])[0])),
                                  orientation=int(orientation(pose[p1], pose[p2], pose[i]))))
        if motor is None:
            raise LinkageFormatError("from_pose: kinds must contain one 'motor'")
        return cls(motor=motor, nodes=tuple(nodes), end_effector=names[end_effector])

    # -- JSON --------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The ``linkage-micp/1`` document (extra fields kept)."""
        return {
            "format": FORMAT,
            "motor": self.motor.to_dict(),
            "nodes": [n.to_dict() for n in self.nodes],
            "end_effector": self.end_effector,
            **self.extra,
        }

    @classmethod
    def from_dict(cls, doc: Any) -> Linkage:
        """Read a ``linkage-micp/1`` document; unknown fields are kept in ``extra``."""
        if not isinstance(doc, Mapping):
            raise LinkageFormatError(f"a linkage document is a JSON object, got {type(doc).__name__}")
        tag = doc.get("format", FORMAT)
        if tag != FORMAT:
            raise LinkageFormatError(f"field 'format' is {tag!r}; this library reads {FORMAT!r}")
        for key in ("motor", "nodes", "end_effector"):
            if key not in doc:
                raise LinkageFormatError(f"field {key!r} is missing")
        if not isinstance(doc["nodes"], Sequence) or isinstance(doc["nodes"], str):
            raise LinkageFormatError(f"field 'nodes' must be a list, got {doc['nodes']!r}")
        if not isinstance(doc["end_effector"], str):
            raise LinkageFormatError(f"field 'end_effector' must be a node id (a string), got {doc['end_effector']!r}")
        known = {"format", "motor", "nodes", "end_effector"}
        return cls(
            motor=Motor.from_dict(doc["motor"]),
            nodes=tuple(Node.from_dict(n, i) for i, n in enumerate(doc["nodes"])),
            end_effector=doc["end_effector"],
            extra={k: v for k, v in doc.items() if k not in known},
        )

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_json(cls, text: str) -> Linkage:
        try:
            doc = json.loads(text)
        except ValueError as exc:   # JSONDecodeError, or an integer of more than 4300 digits
            raise LinkageFormatError(f"not valid JSON: {exc}") from None
        except RecursionError:
            raise LinkageFormatError("not valid JSON: arrays or objects nested too deeply; "
                                     "give a linkage-micp/1 document") from None
        return cls.from_dict(doc)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        with atomic_path(path) as tmp:
            tmp.write_text(self.to_json() + "\n")
        return path

    @classmethod
    def load(cls, path: str | Path) -> Linkage:
        """Read a ``linkage-micp/1`` JSON file; errors are one line starting with the path."""
        return read_input(path, cls.from_json, LinkageFormatError, "linkage file", "a linkage-micp/1 JSON file")

    # -- CAD export and notebook display (linkage_micp.cad, linkage_micp.display) ---------------
    def to_dxf(self, path: str | Path, t: float = 0.0, rod_width: float | None = None) -> Path:
        """Write a DXF drawing at crank angle ``t`` (radians); see :func:`linkage_micp.cad.export_dxf`."""
        from .cad import export_dxf

        return export_dxf(self, path, t, rod_width)

    def to_svg(self, path: str | Path, t: float = 0.0, rod_width: float | None = None) -> Path:
        """Write an SVG drawing at crank angle ``t`` (radians); see :func:`linkage_micp.cad.export_svg`."""
        from .cad import export_svg

        return export_svg(self, path, t, rod_width)

    def _repr_png_(self) -> bytes:
        """The figure of :func:`linkage_micp.plotting.draw_linkage`, for Jupyter."""
        from .display import linkage_png

        return linkage_png(self)

    def _repr_html_(self) -> str:
        """The figure and a table of the nodes, for Jupyter."""
        from .display import linkage_html

        return linkage_html(self)
