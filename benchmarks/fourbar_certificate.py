"""How far a direct proof is that no four-bar fits the five-node target (issue #3's open goal).

The MICP cannot prove the five-node start at (K, T, S) = (5, 10, 9) optimal in 60 s: with the
anchor cuts its bound stops at 4 w, because its relaxation lets the four-bar branch fit the curve
at error 0 (``micp_scaling.py --diagnose``). A proof needs: every four-bar (crank pin ``a_t``,
coupler point ``p_t`` on the crank pin, rocker joint ``n_t = a_t + R(psi_t) u`` on a circle
around a fixed ``b``) misses some sample by more than ``delta = sqrt(w) = 0.01`` (normalized
units). This script measures what that costs by an interval branch-and-bound over the eight
four-bar parameters ``(cx, cy, r, phi, |u|, arg u, bx, by)`` (both crank directions; joints in the
box ``[-B, B]^2``, rods and ``|u|`` at least ``Lmin``):

* stage 1: the crank-pin sets are annular sectors (exact distances), so the coupler length
  ``l1`` lies in the intersection over the samples of ``[dmin - delta, dmax + delta]``, and each
  coupler angle ``psi_t`` in an exact interval;
* stage 2: the rocker-joint sets are annular sectors around the crank pins; the rocker length
  ``l2`` must lie in the intersection of their distance intervals from the box of ``b`` (the crank
  centre's uncertainty folded into that box), and a first-order pair test in the offset of ``b``
  prunes further;
* the crank parameters are split first to cells of width ``crank_res``, then all eight, depth
  first in vectorized batches. Every pruning step is an outer bound (absolute slack ``EPS``).

``certified`` means: every four-bar has ``sum_t |p_t - q_t|^2 > delta^2``. The four-bar target
(the control) must never be certified.

Usage::

    python benchmarks/fourbar_certificate.py              # about 14 minutes on 2 cores
    python benchmarks/fourbar_certificate.py --workers 2  # the runs two at a time

``--workers N`` / ``--scheduler ADDR`` run the rows of :data:`RUNS` as independent tasks
(``_common.run_tasks``); each search's time limit is its own clock, so a run cut off by ``time``
may bound fewer boxes beside another run than alone.

Writes ``benchmarks/results/fourbar_certificate/full.{md,json}``.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from _common import add_runner_arguments, command, finish_machine, machine, machine_line, run_tasks, table, write_results
from linkage_micp.kinematics import simulate
from linkage_micp.references import compact_five_node, compact_four_bar
from linkage_micp.target import normalize

TWO_PI = 2.0 * np.pi
EPS = 1e-9


def _wrap(x):
    return (x + np.pi) % TWO_PI - np.pi


def sector_dist(px, py, R1, R2, th_mid, half):
    """Exact min and max distance from points (px, py) (relative to the sector apex) to the
    annular sector {R e^{i th}: R1 <= R <= R2, |th - th_mid| <= half} (half >= pi: annulus)."""
    d = np.hypot(px, py)
    D = np.abs(_wrap(np.arctan2(py, px) - th_mid))          # angular offset in [0, pi]
    phim = np.clip(D - half, 0.0, np.pi)                     # offset to nearest edge ray (0 if inside)
    x = d * np.cos(phim)
    y = d * np.sin(phim)
    dmin = np.hypot(x - np.clip(x, R1, R2), y)
    cM = np.cos(np.minimum(D + half, np.pi))                 # farthest angle in the sector
    dd = d * d
    s1 = R1 * R1 + dd - 2.0 * R1 * d * cM
    s2 = R2 * R2 + dd - 2.0 * R2 * d * cM
    dmax = np.sqrt(np.maximum(np.maximum(s1, s2), 0.0))
    return dmin, dmax


def evaluate(q, L, H, delta, s, min_length=0.1, need_stage2=True):
    """Bounds for boxes L, H (N, 8). Returns (keep mask, split scores (N, 8))."""
    T = len(q)
    steps = s * TWO_PI * np.arange(T) / T
    m = 0.5 * (L + H)
    h = 0.5 * (H - L)
    tol = delta + EPS
    # ---- stage 1: crank pin sets A_t = c-box (+) annular sector
    hc = np.hypot(h[:, 0], h[:, 1])
    r1, r2, hp = L[:, 2], H[:, 2], h[:, 3]
    th = m[:, 3, None] + steps[None]                          # (N, T)
    rel = q[None] - m[:, None, :2]                            # q_t - c0
    dmin, dmax = sector_dist(rel[..., 0], rel[..., 1], r1[:, None], r2[:, None], th, hp[:, None])
    l1lo = np.maximum(np.max(dmin - hc[:, None], 1) - tol, min_length)
    l1hi = np.min(dmax + hc[:, None], 1) + tol
    ok = l1lo <= l1hi
    # disk enclosure of a_t
    rm = m[:, 2]
    cth, sth = np.cos(th), np.sin(th)
    a0x = m[:, 0, None] + rm[:, None] * cth
    a0y = m[:, 1, None] + rm[:, None] * sth
    rho = hc + h[:, 2] + r2 * 2.0 * np.sin(np.minimum(hp, np.pi) / 2.0) + EPS
    vx = q[None, :, 0] - a0x
    vy = q[None, :, 1] - a0y
    Dv = np.hypot(vx, vy)
    eta = delta + rho[:, None]
    # disk(v, eta) must meet the annulus [l1lo, l1hi]
    ok &= np.all((Dv - eta <= l1hi[:, None] + EPS) & (Dv + eta >= l1lo[:, None] - EPS), 1)
    # angular half width of disk(v, eta) cap annulus[l1lo, l1hi]
    Rstar = np.sqrt(np.maximum(Dv * Dv - eta * eta, 0.0))
    Rc = np.clip(Rstar, l1lo[:, None], l1hi[:, None])
    g = (Rc * Rc + Dv * Dv - eta * eta) / np.maximum(2.0 * Rc * Dv, 1e-300)
    dpsi = np.where(Dv > eta, np.arccos(np.clip(g, -1.0, 1.0)), np.pi) + EPS
    psi0 = np.arctan2(vy, vx)
    crank_err = rho * (1.0 + H[:, 4] / np.maximum(l1lo, min_length))
    if not need_stage2:
        return ok, crank_err
    # ---- stage 2: rocker joint sets
    # The crank-centre offset dc translates every n_t alike: |n_t - b| = |n'_t - (b - dc)| with
    # n'_t built on c0, so it is folded into an enlarged b box (half widths hb + hc), and only the
    # (r, phi) part of the crank-pin uncertainty (rho2) translates n'_t independently per t.
    b0 = m[:, 6:8]
    hbv = h[:, 6:8] + h[:, 0:2]
    hb = np.hypot(hbv[:, 0], hbv[:, 1])
    rho2 = h[:, 2] + r2 * 2.0 * np.sin(np.minimum(hp, np.pi) / 2.0) + EPS
    half = np.minimum(dpsi + h[:, 5, None], np.pi)
    d2min, d2max = sector_dist(b0[:, None, 0] - a0x, b0[:, None, 1] - a0y, L[:, 4, None], H[:, 4, None],
                               psi0 + m[:, 5, None], half)
    slack = (rho2 + hb)[:, None]
    l2lo = np.maximum(np.max(d2min - slack, 1), min_length)
    l2hi = np.min(d2max + slack, 1)
    ok &= l2lo <= l2hi + EPS
    j = np.flatnonzero(ok)                     # the costlier pair test only on the survivors
    if len(j):
        ok[j] = _pair_test(a0x[j], a0y[j], L[j], H[j], m[j], hbv[j], psi0[j], half[j], rho2[j],
                           d2min[j], d2max[j], l2lo[j], l2hi[j])
    return ok, crank_err


def _pair_test(a0x, a0y, L, H, m, hbv, psi0, half, rho, d2min, d2max, l2lo, l2hi):
    """First-order (in the b offset db = b - b0) bounds, rigorous:
    lo_t + e_t.db <= l2 <= hi_t + e_t.db for every t, with e_t a unit vector; eliminating l2
    gives, for all pairs (t, t'), lo_t - hi_t' - |e_t - e_t'|.hb_vec <= 0 (min over the b box).
      lower: |n - b| >= (b - n).e = (b0 - n).e + db.e >= min_{n in S_t} (b0 - n).e - rho + db.e
      upper: |x - y| <= |x| - xhat.y + |y|^2/(2|x|) for x = n - b0, y = db (valid for x != 0), and
             -xhat.db <= e.db + |e_n - e||db| with |e_n - e| <= 2 sin(beta/2), beta the largest angle
             between e and b0 - n over the (disk-enclosed) set of n."""
    b0x, b0y = m[:, 6, None], m[:, 7, None]
    R1, R2 = L[:, 4, None], H[:, 4, None]
    Rm = 0.5 * (R1 + R2)
    hbx, hby = hbv[:, 0, None], hbv[:, 1, None]
    hb = np.hypot(hbx, hby)
    thm = psi0 + m[:, 5, None]
    n0x = a0x + Rm * np.cos(thm)
    n0y = a0y + Rm * np.sin(thm)
    ex, ey = b0x - n0x, b0y - n0y
    d0 = np.hypot(ex, ey)
    ex = ex / np.maximum(d0, 1e-300)
    ey = ey / np.maximum(d0, 1e-300)
    # max over the annular sector (apex a0) of n.e  ->  a0.e + max_R,th R cos(th - th_e)
    the = np.arctan2(ey, ex)
    off = np.clip(np.abs(_wrap(the - thm)) - half, 0.0, np.pi)
    co = np.cos(off)
    maxproj = a0x * ex + a0y * ey + np.where(co >= 0, R2 * co, R1 * co)
    r = rho[:, None]
    lo = b0x * ex + b0y * ey - maxproj - r
    # enclosing disk of the sector around n0: radius <= (R2-R1)/2 + R2 * 2 sin(half/2)
    sig = 0.5 * (R2 - R1) + R2 * 2.0 * np.sin(np.minimum(half, np.pi) / 2.0) + r
    dm = d2min - r
    valid = (d0 > sig) & (dm > 0)
    sinb = np.clip(sig / np.maximum(d0, 1e-300), 0.0, 1.0)
    kap = 2.0 * np.sin(np.arcsin(sinb) / 2.0)
    hi = d2max + r + kap * hb + hb * hb / (2.0 * np.maximum(dm, 1e-300))
    # fall back to the plain interval where the linearization is not valid
    lo = np.where(valid, lo, d2min - r - hb)
    hi = np.where(valid, hi, d2max + r + hb)
    ex = np.where(valid, ex, 0.0)
    ey = np.where(valid, ey, 0.0)
    lo = lo - EPS
    hi = hi + EPS
    # pairs
    gap = lo[:, :, None] - hi[:, None, :] - (np.abs(ex[:, :, None] - ex[:, None, :]) * hbx[:, :, None]
                                             + np.abs(ey[:, :, None] - ey[:, None, :]) * hby[:, :, None])
    ok = np.max(gap.reshape(len(lo), -1), 1) <= 0.0
    # l2 >= Lmin and the plain l2 interval against the linear bounds
    ok &= np.all(l2lo[:, None] - hi - (np.abs(ex) * hbx + np.abs(ey) * hby) <= 0.0, 1)
    ok &= np.all(lo - l2hi[:, None] - (np.abs(ex) * hbx + np.abs(ey) * hby) <= 0.0, 1)
    return ok


W_SPLIT = [1.0, 1.0, 0.6, 0.3]     # weights: crank error, |u| width, arg-u width, b width


def _split_scores(L, H, crank_err):
    h = 0.5 * (H - L)
    crank = np.stack([h[:, 0], h[:, 1], h[:, 2], H[:, 2] * h[:, 3]], 1)
    kc = np.argmax(crank, 1)
    w = W_SPLIT
    other = np.stack([w[0] * crank_err, w[1] * h[:, 4], w[2] * H[:, 4] * h[:, 5],
                      w[3] * np.hypot(h[:, 6], h[:, 7])], 1)
    ko = np.argmax(other, 1)
    dim = np.where(ko == 0, kc, np.where(ko == 1, 4, np.where(ko == 2, 5, np.where(h[:, 6] >= h[:, 7], 6, 7))))
    return dim, other.max(1)


def _l1_slack(q, L, H, delta, s, min_length):
    T = len(q)
    steps = s * TWO_PI * np.arange(T) / T
    m = 0.5 * (L + H)
    th = m[:, 3, None] + steps[None]
    D = np.hypot(q[None, :, 0] - m[:, 0, None] - m[:, 2, None] * np.cos(th),
                 q[None, :, 1] - m[:, 1, None] - m[:, 2, None] * np.sin(th))
    return -(D.max(1) - D.min(1))


def _bisect(L, H, dim):
    idx = np.arange(len(L))
    mid = 0.5 * (L[idx, dim] + H[idx, dim])
    L2 = L.copy()
    H1 = H.copy()
    H1[idx, dim] = mid
    L2[idx, dim] = mid
    return np.concatenate([L, L2]), np.concatenate([H1, H])


def certify_no_fourbar(q, delta, box=1.5, min_length=0.1, max_boxes=50_000_000, time_limit=60.0,
                       batch=4096, tiny=2e-4, crank_res=0.01):
    """Branch-and-bound certificate. certified=True means: for every four-bar of the model (both
    crank directions, Lmin <= |u| <= 2 sqrt(2) box) some sample has |p_t - q_t| > delta, hence
    sum_t |p_t - q_t|^2 > delta^2. certified=False with reason 'tiny box' means a box of size
    < `tiny` survived every test (a near-feasible mechanism; its bounds are in result['box']);
    'budget'/'time' mean the search was cut off (no conclusion).
    Phase 1: crank-only (stage 1) bisection to crank cells of size < crank_res; phase 2: full
    8-D bisection of the surviving cells, depth first in batches."""
    q = np.asarray(q, float)
    B = float(box)
    Umax = 2.0 * np.sqrt(2.0) * B
    t0 = time.time()
    n = 0
    info = {}

    def out(cert, reason, **kw):
        return dict(certified=cert, boxes=n, seconds=time.time() - t0, reason=reason, info=info, **kw)

    for s in (1, -1):
        lo = np.array([[-B, -B, min_length, 0.0, min_length, 0.0, -B, -B]])
        hi = np.array([[B, B, 2.0 * np.sqrt(2.0) * B, TWO_PI, Umax, TWO_PI, B, B]])
        # ---- phase 1 (breadth first, crank dims only)
        cells_L, cells_H = [], []
        L, H = lo, hi
        n1 = 0
        while len(L):
            n += len(L)
            n1 += len(L)
            ok, _ = evaluate(q, L, H, delta, s, min_length, need_stage2=False)
            L, H = L[ok], H[ok]
            h = 0.5 * (H - L)
            sc = np.stack([h[:, 0], h[:, 1], h[:, 2], H[:, 2] * h[:, 3]], 1)
            leaf = sc.max(1) < 0.5 * crank_res
            cells_L.append(L[leaf])
            cells_H.append(H[leaf])
            L, H, sc = L[~leaf], H[~leaf], sc[~leaf]
            L, H = _bisect(L, H, np.argmax(sc, 1))
            if n > max_boxes or time.time() - t0 > time_limit:
                return out(False, 'budget' if n > max_boxes else 'time')
        L, H = np.concatenate(cells_L), np.concatenate(cells_H)
        info[s] = dict(phase1_boxes=n1, crank_cells=len(L))
        if len(L):   # most promising cells (widest stage-1 l1 interval) first; order only
            L[:, 4:], H[:, 4:] = lo[0, 4:], hi[0, 4:]
            order = np.argsort(-_l1_slack(q, L, H, delta, s, min_length), kind='stable')
            L, H = L[order], H[order]
        # ---- phase 2 (depth first)
        stack = [(L, H)] if len(L) else []
        n2 = 0
        while stack:
            L, H = stack.pop()
            if len(L) < batch and stack:       # merge small batches (depth first order kept)
                parts = [(L, H)]
                k = len(L)
                while stack and k < batch:
                    parts.append(stack.pop())
                    k += len(parts[-1][0])
                L = np.concatenate([p[0] for p in parts])
                H = np.concatenate([p[1] for p in parts])
            if len(L) > batch:
                stack.append((L[batch:], H[batch:]))
                L, H = L[:batch], H[:batch]
            n += len(L)
            n2 += len(L)
            ok, crank_err = evaluate(q, L, H, delta, s, min_length)
            if n > max_boxes or time.time() - t0 > time_limit:
                info[s]['phase2_boxes'] = n2
                return out(False, 'budget' if n > max_boxes else 'time')
            if not ok.any():
                continue
            L, H, crank_err = L[ok], H[ok], crank_err[ok]
            dim, size = _split_scores(L, H, crank_err)
            small = size < tiny
            if small.any():
                i = int(np.argmax(small))
                info[s]['phase2_boxes'] = n2
                return out(False, f'tiny box survives (s={s})', box=(L[i], H[i]))
            stack.append(_bisect(L, H, dim))
        info[s]['phase2_boxes'] = n2
    return out(True, 'all boxes pruned')


RUNS = (("five_node", 0.001, 200.0), ("five_node", 0.002, 200.0), ("five_node", 0.003, 300.0),
        ("five_node", 0.01, 60.0), ("four_bar", 0.001, 60.0))
"""(target, delta, time limit in s): the deltas that close, the one the goal needs (w = 1e-4), and
the control."""

TARGETS = {"five_node": compact_five_node, "four_bar": compact_four_bar}


def run(name: str, delta: float, limit: float) -> dict:
    """One row of :data:`RUNS`: the certificate search on target ``name`` at T = 10."""
    q = normalize(simulate(TARGETS[name](), 10).end_effector_path)[0]
    result = certify_no_fourbar(q, delta, time_limit=limit)
    return {"target": name, "T": 10, "delta": delta, "time_limit": limit,
            **{k: result[k] for k in ("certified", "reason", "boxes", "seconds")}, "phases": result["info"]}


def progress_line(row: dict) -> str:
    """One finished run on one line."""
    return f"delta {row['delta']:g}: certified {row['certified']} ({row['reason']}), {row['boxes']} boxes, {row['seconds']:.0f} s"


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_runner_arguments(parser, default=1)   # serial unless asked
    args = parser.parse_args(argv)
    info = machine()
    tasks = {f"{name} delta {delta:g}": (name, delta, limit) for name, delta, limit in RUNS}
    rows = run_tasks(args, run, tasks, describe=progress_line)
    info = finish_machine(info)
    columns = ("target", "T", "delta", "time_limit", "certified", "reason", "boxes", "seconds")
    markdown = ["# A direct proof that no four-bar fits the five-node target", "",
                f"`{command('fourbar_certificate.py', argv)}`", "", machine_line(info), "",
                "`certified`: every four-bar (both directions, joints in [-1.5, 1.5]^2, rods >= 0.1) misses "
                "some sample by more than `delta` (normalized units), so its error exceeds `delta^2`. The "
                "MICP's five-node proof at w = 1e-4 needs `delta` = 0.01. `reason` `time`: the search was cut "
                "off at the limit (no conclusion).", "",
                *table(columns, ([r[k] for k in columns] for r in rows))]
    write_results("fourbar_certificate", "full", markdown, {"machine": info, "rows": rows})


if __name__ == "__main__":
    main(sys.argv[1:])
