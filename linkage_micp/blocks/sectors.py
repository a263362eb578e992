"""SO(2) sectors keeping a movable node away from singular configurations (Eq. sectorFinal).

A movable node ``N`` with parents ``P1``, ``P2`` is singular when its rods are parallel, i.e.
when the angle between ``u = P1 - N`` and ``v = P2 - N`` is 0 or pi. The paper keeps that angle
away from 0 and pi with linear constraints and a logarithmic number of binaries:

* the circle of directions is covered by ``2M`` closed sectors of width ``w = pi / M``; sector
  ``j`` holds the directions of angle in ``[j w, (j+1) w]``;
* one sector is chosen (:class:`~linkage_micp.blocks.sos.LogChoice`, ``ceil(log2(2M))``
  binaries) and ``u`` must point into it;
* ``v`` must point into a cone that depends on the sector and on the node's orientation ``o``
  (``o = 1``: ``cross(u, v) > 0``, orientation +1; ``o = 0``: orientation -1)::

      o = 1:  angle(v) in [(j+2) w + eps, (j+M-1) w]
      o = 0:  angle(v) in [(j+2-M) w, (j-1) w - eps]

Guarantee (:func:`guaranteed_angle_range`): for every ``u`` in sector ``j`` and every ``v`` in
its cone, the angle from ``u`` to ``v``, measured counter-clockwise when ``o = 1`` and clockwise
when ``o = 0``, lies in ``[w + eps, pi - w]``. So every MICP answer has, at this node and
sample, a transmission angle at least ``min(w + eps, w)`` away from 0 and pi, i.e.
``|sin| >= sin(min(pi/M + eps, pi/M))``. The price is conservatism: for a given ``u`` at
counter-clockwise offset ``t`` in ``[0, w]`` inside its sector only the angles
``[2w + eps - t, pi - w - t]`` (``o = 1``), resp. ``[w + eps + t, pi - 2w + t]`` (``o = 0``),
are admitted; the union over the sectors holding ``u`` is the whole guaranteed range when ``u``
lies on a sector boundary. The cones are non-empty exactly when ``-w < eps < (M-3) w``, hence
``M >= 3``.

A direction ``d`` lies in the cone from ``a`` to ``b`` (width below pi) exactly when
``cross(a, d) >= 0`` and ``cross(d, b) >= 0``: linear constraints in the components of ``u``
and ``v``. Each is relaxed with big-M when its alternative is not selected; big-M is taken from
the arguments (the ``bound`` option, or interval arithmetic on the variables' bounds), never a
fixed ``2B``, which is too small for differences of positions in ``[-B, B]``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from pyomo.common.config import ConfigDict, ConfigValue, PositiveFloat, PositiveInt
from pyomo.contrib.fbbt.fbbt import compute_bounds_on_expr
from pyomo.core.base.block import declare_custom_block
from pyomo.environ import Constraint, Expression

from linkage_micp.blocks.base import LibraryBlockData, current, label, parse_options, set_value, violations
from linkage_micp.blocks.sos import LogChoice
from linkage_micp.errors import OptionsError
from linkage_micp.kinematics.core import cross

if TYPE_CHECKING:
    from linkage_micp.blocks.mechanism import Start

__all__ = ["SectorCone", "SectorConeData", "guaranteed_angle_range", "sector_cones"]

_SIDES = ("lo", "hi")
_SIGNS = (1, -1)


def _check(sectors: int, eps: float) -> float:
    """Sector width ``pi / sectors``, after checking that the cones are non-empty."""
    if isinstance(sectors, bool) or not isinstance(sectors, int) or sectors < 3:
        raise OptionsError(
            f"sectors (M) must be an integer >= 3 so that v has room, got {sectors!r}"
        )
    w = math.pi / sectors
    if not (-w < eps < (sectors - 3) * w):
        raise OptionsError(
            f"eps={eps!r} leaves no admissible direction with M={sectors} sectors: need "
            f"{-w:.6g} < eps < {(sectors - 3) * w:.6g}; raise M or shrink eps"
        )
    return w


def guaranteed_angle_range(sectors: int, eps: float = 0.0) -> tuple[float, float]:
    """``(pi/M + eps, pi - pi/M)``: the range of the angle from ``u`` to ``v`` (Eq. sectorFinal).

    Measured counter-clockwise for orientation +1 and clockwise for -1; holds for every point
    the sector constraints admit. Its distance from 0 and pi is at least
    ``min(pi/M + eps, pi/M)``, the transmission angle every MICP answer keeps.
    """
    w = _check(sectors, eps)
    return (w + eps, math.pi - w)


def sector_cones(sectors: int, eps: float, j: int) -> dict[str, tuple[float, float]]:
    """Boundary angles ``(from, to)`` of the cones of sector ``j``: keys "u", "+1", "-1"."""
    w = _check(sectors, eps)
    return {
        "u": (j * w, (j + 1) * w),
        "+1": ((j + 2) * w + eps, (j + sectors - 1) * w),
        "-1": ((j + 2 - sectors) * w, (j - 1) * w - eps),
    }


def _unit(angle: float) -> tuple[float, float]:
    """``(cos, sin)`` with round-off below 1e-15 snapped to 0 (clean LP coefficients)."""
    c, s = math.cos(angle), math.sin(angle)
    return (0.0 if abs(c) < 1e-15 else c, 0.0 if abs(s) < 1e-15 else s)


def _side(b: "SectorConeData", pair: tuple, angle: float, side: str):
    """``cross(a, d)`` (side "lo", boundary ``a``) or ``cross(d, a)`` ("hi"), and its big-M."""
    ax, ay = _unit(angle)
    dx, dy = pair
    sign = 1.0 if side == "lo" else -1.0
    body = sum(c * d for c, d in ((sign * ax, dy), (-sign * ay, dx)) if c != 0.0)
    if b.bound is not None:
        big_m = (abs(ax) + abs(ay)) * b.bound
    else:
        lower, _ = compute_bounds_on_expr(body, ignore_fixed=True)
        if lower is None:
            raise OptionsError(
                f"{label(b)}: cannot bound {body} from the variables' bounds; give option "
                "'bound' (|component| <= bound) or finite bounds on the variables of u and v"
            )
        big_m = max(0.0, -lower)
    b.big_m = max(b.big_m, big_m)
    return body, big_m


def _relaxed(b: "SectorConeData", j: int) -> Any:
    """0 when the block is active and sector ``j`` is chosen, an integer >= 1 otherwise."""
    return b.choice.indicator_gap(j) + (1 - b.switch)


def _u_rule(b: "SectorConeData", j: int, side: str):
    angles = sector_cones(b.sectors, b.eps, j)["u"]
    body, big_m = _side(b, (b.ux, b.uy), angles[_SIDES.index(side)], side)
    return body >= -big_m * _relaxed(b, j)


def _v_rule(b: "SectorConeData", j: int, sign: int, side: str):
    angles = sector_cones(b.sectors, b.eps, j)["+1" if sign == 1 else "-1"]
    body, big_m = _side(b, (b.vx, b.vy), angles[_SIDES.index(side)], side)
    wrong_orientation = (1 - b.orientation) if sign == 1 else b.orientation
    return body >= -big_m * (_relaxed(b, j) + wrong_orientation)


_CONFIG = ConfigDict()
_CONFIG.declare("u", ConfigValue(
    description="(ux, uy): the rod vector P1 - N, a pair of Vars / linear expressions",
))
_CONFIG.declare("v", ConfigValue(
    description="(vx, vy): the rod vector P2 - N, a pair of Vars / linear expressions",
))
_CONFIG.declare("orientation", ConfigValue(
    description="binary o (caller-made, shared across samples) or 0/1: 1 means cross(u, v) > 0",
))
_CONFIG.declare("sectors", ConfigValue(
    domain=PositiveInt, description="M: the circle is cut into 2M sectors of width pi/M (M >= 3)",
))
_CONFIG.declare("eps", ConfigValue(
    default=0.0, domain=float,
    description="extra margin (radians) of the angle from u to v above pi/M; may be negative",
))
_CONFIG.declare("bound", ConfigValue(
    default=None, domain=PositiveFloat,
    description="R with |ux|, |uy|, |vx|, |vy| <= R; default: from the variables' bounds",
))
_CONFIG.declare("binaries", ConfigValue(
    default=None, description="caller-made sector binaries, ceil(log2(2M)) of them",
))
_CONFIG.declare("active", ConfigValue(
    default=1, description="1, or a binary / expression; every constraint is relaxed when 0",
))


@declare_custom_block("SectorCone", rule="build")
class SectorConeData(LibraryBlockData):
    """Sector constraints of one movable node at one sample (paper Eq. sectorFinal).

    Options: ``u``, ``v`` (pairs), ``orientation``, ``sectors`` (M >= 3), ``eps`` (0.0),
    ``bound`` (default: from the variables' bounds), ``binaries`` (caller-made sector binaries),
    ``active`` (1). Usage::

        m.cone = SectorCone(u=(m.p1x - m.nx, m.p1y - m.ny), v=(m.p2x - m.nx, m.p2y - m.ny),
                            orientation=m.o, sectors=6, eps=0.05)

    Adds ``.choice`` (a LogChoice over the 2M sectors: ``ceil(log2(2M))`` binaries unless
    ``binaries`` is given), ``.u_cone[j, side]`` (u in sector j) and ``.v_cone[j, sign, side]``
    (v in the cone of sector j for orientation ``sign``), ``sign`` = +1 for ``o = 1`` and -1 for
    ``o = 0``, ``side`` in ("lo", "hi"). Constraint ``(j, sign)`` is ``cross(...) >= -big_m *
    gap`` with ``gap`` = mismatches of the sector code + ``(1 - active)`` + orientation mismatch.
    Guarantee: see the module docstring and :func:`guaranteed_angle_range`.

    Records: ``method`` ("log"), ``n_binaries``, ``binaries``, ``sectors``, ``eps``,
    ``sector_width`` (pi/M), ``angle_range``, ``min_transmission_angle``
    (``min(pi/M + eps, pi/M)``), ``big_m`` (the largest big-M used).
    Deliberately not added: anything against ``u = 0`` or ``v = 0`` (a zero vector has no
    direction and meets every cone; rod-length lower bounds exclude it), and any tie between
    the sector binaries of different samples.
    """

    CONFIG = _CONFIG

    def build(self, *index: Any, **options: Any) -> None:
        """Add the sector choice and the cone constraints (keyword options: see ``CONFIG``)."""
        cfg = parse_options(self, self.CONFIG, options)
        for name in ("u", "v", "orientation", "sectors"):
            if cfg[name] is None:
                raise OptionsError(f"{label(self)}: option {name!r} is required")
        for name in ("u", "v"):
            if len(tuple(cfg[name])) != 2:
                raise OptionsError(f"{label(self)}: option {name!r} must be a pair (x, y)")
        try:
            self.sector_width = _check(cfg.sectors, cfg.eps)
        except OptionsError as err:
            raise OptionsError(f"{label(self)}: {err}") from err
        self.method = "log"
        self.sectors = cfg.sectors
        self.eps = cfg.eps
        self.bound = cfg.bound
        self.angle_range = guaranteed_angle_range(cfg.sectors, cfg.eps)
        self.min_transmission_angle = min(self.angle_range[0], math.pi - self.angle_range[1])
        self.big_m = 0.0
        (ux, uy), (vx, vy) = tuple(cfg.u), tuple(cfg.v)
        self.ux, self.uy = Expression(expr=ux), Expression(expr=uy)
        self.vx, self.vy = Expression(expr=vx), Expression(expr=vy)
        self.orientation = Expression(expr=cfg.orientation)
        self.switch = Expression(expr=cfg.active)
        self.choice = LogChoice(n=2 * cfg.sectors, binaries=cfg.binaries)
        self.n_binaries = self.choice.n_binaries
        self.binaries = self.choice.binaries
        sector_ids = range(2 * cfg.sectors)
        self.u_cone = Constraint(sector_ids, _SIDES, rule=_u_rule)
        self.v_cone = Constraint(sector_ids, _SIGNS, _SIDES, rule=_v_rule)

    def assign(self, start: Start | None = None) -> None:
        """The orientation binary (when it is a variable: 1 for ``cross(u, v) >= 0``) and the
        sector at the current ``u``, ``v``: the first sector holding ``u`` whose cone holds
        ``v`` (the sector of ``u`` when none does). An inactive block gets orientation 0 and
        sector 0 (all binaries 0)."""
        u = (current(self.ux), current(self.uy))
        v = (current(self.vx), current(self.vy))
        active = current(self.switch) >= 0.5
        orientation = self.orientation.expr
        if getattr(orientation, "is_variable_type", lambda: False)():
            set_value(orientation, 1.0 if active and cross(u, v) >= 0 else 0.0)
        if not active:
            for z in self.binaries:
                set_value(z, 0.0)
            return
        width, count = self.sector_width, 2 * self.sectors
        base = int(math.floor((math.atan2(u[1], u[0]) % (2 * math.pi)) / width)) % count
        for j in (base, (base - 1) % count, (base + 1) % count, base):
            for z, bit in zip(self.binaries, self.choice.codes[j]):
                set_value(z, bit)
            if not violations(self):
                return
