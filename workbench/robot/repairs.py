"""Layer by layer: the orientation and arm configuration of each layer, then the repairs of each
line that still has problems (other configurations, reversed, a larger standoff, both).

Updates are human-readable path changes; ``tried`` says, per unrepaired line (its first plan pose),
what was tried.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from workbench.progress import Progress, no_progress
from workbench.robot.blocks import Block, where
from workbench.robot.errors import RobotCancelled, RunAbandoned
from workbench.robot.solver import Candidate, IkSolution, PoseSolver, PoseTable


class LayerRepairs:
    """Solves the blocks of a plan into ``table`` with ``solver``; collects ``updates`` and ``tried``.

    ``cancelled`` is polled before each layer and line (:class:`RobotCancelled` when it says so);
    ``give_up(left_out)`` after each layer with the (plan layer, line) keys of every line left out so
    far (a line with a problem here is never exported): :class:`RunAbandoned` when it says so.
    """

    def __init__(self, solver: PoseSolver, table: PoseTable, cancelled: Callable[[], bool] | None = None,
                 progress: Progress = no_progress, give_up: Callable[[set], bool] | None = None):
        self.solver, self.table, self.opt = solver, table, solver.opt
        self.cancelled: Callable[[], bool] = cancelled or (lambda: False)
        self.give_up = give_up
        self.left_out: set[tuple[int, int]] = set()
        self.solved: set[tuple[int, int]] = set()  # the lines of the layers done without a problem
        self.progress = progress
        self.updates: list[str] = []
        self.tried: dict[int, str] = {}

    def _check_cancelled(self) -> None:
        if self.cancelled():
            raise RobotCancelled("robot stages cancelled")

    def _standoff_options(self, layer: int) -> tuple[list[float], float]:
        """Extra standoffs (mm) to try on a layer and the largest the depth of field allows."""
        L = self.table.layers[layer]
        lo, _ = L.occupied_mm
        h = self.table.plan.params.depth_of_field_mm
        d_max = lo - (L.mid_height_mm - h / 2.0)
        if d_max < 1.0:
            return [], max(d_max, 0.0)
        return [math.floor(d_max * f * 10.0) / 10.0 for f in self.opt.standoff_fractions], d_max

    def solve_blocks(self, blocks: list[Block]) -> None:
        """Each block from the previous one's last joints: the best seed and orientation of the whole
        layer, then :meth:`repair_unit` per line."""
        sv, tb = self.solver, self.table
        q_prev = sv.q_home.copy()
        for done, b in enumerate(blocks):
            self._check_cancelled()
            self.progress(0.9 * done / max(len(blocks), 1), f"robot stages: layer {done + 1} of {len(blocks)}")
            body = b.body()
            if not len(body):
                continue
            sizes = np.cumsum([len(b.unit(t)) for t in range(len(b.lines))])[:-1]

            def unit_bad(c: Candidate, sizes=sizes) -> int:
                """Number of lines (with approach / retract) of the candidate that have a problem."""
                return sum(bool(part.any()) for part in np.split(c.bad, sizes))

            cands: list[Candidate] = []
            best_key: list[tuple] = []  # the best (lines, poses with problems, flip, seed time) so far

            def key_of(c: Candidate, unit_bad=unit_bad) -> tuple:
                return (unit_bad(c), c.n_bad, c.flip, c.seed_time)

            def worth(c: Candidate, best_key=best_key, key_of=key_of) -> bool:
                """With the problems found so far (a lower bound): can the candidate still be the best? A tie
                loses (the first of equal candidates is kept), so one that can only tie is not checked on."""
                return not best_key or key_of(c) < best_key[0]

            hot = np.zeros(len(body), dtype=bool)  # poses that collided in a candidate: checked first
            for flip in (False, True):
                T = tb.variant(body, flip, 0.0)
                doomed = sv.tool_blocked(T)
                seeds = sv.seeds(T, q_prev, include_ref=sv.robot.opw is None, order_from=q_prev)
                iks = sv.ik_seeds(T, seeds[:1])  # the nearest seed alone (often clean), then the others at once
                for k, s in enumerate(seeds):
                    if k == len(iks):
                        iks += sv.ik_seeds(T, seeds[k:])
                    c = sv.evaluate(body, T, s, flip, 0.0, q_prev, worth=worth, hot=hot, doomed=doomed, ik=iks[k])
                    if c is None:
                        continue
                    cands.append(c)
                    best_key[:] = [min(best_key[0], key_of(c)) if best_key else key_of(c)]
                    if c.n_bad == 0:
                        break  # seeds come nearest first: the first clean one is the best
                if cands and min(c.n_bad for c in cands) == 0:
                    break
            if not cands:  # nothing of the layer passes the reach prefilter
                T = tb.variant(body, False, 0.0)
                F = sv.flange(T)
                tb.commit(
                    Candidate(body, T, IkSolution(np.full((len(body), 6), np.nan), np.zeros(len(body), bool),
                                                  sv.prefilter(F), np.full(len(body), np.inf)),
                              np.zeros(len(body), bool), [() for _ in body], np.zeros(len(body), bool), False, 0.0)
                )  # fmt: skip
                self._maybe_give_up(b)
                continue

            best = min(cands, key=lambda c: (unit_bad(c), c.n_bad, c.flip, c.seed_time))
            if best.flip:
                planned = [c for c in cands if not c.flip]
                before = (
                    min(planned, key=lambda c: c.n_bad).problem_text(self.opt.max_jump_deg)
                    if planned
                    else "every pose out of reach"
                )
                self.updates.append(
                    f"{where(tb.layers, b.layer)}: whole layer reversed (scanner turned 180 deg about its laser "
                    f"axis); planned orientation: {before}; reversed: {best.problem_text(self.opt.max_jump_deg)}"
                )
            tb.commit(best)
            for t in range(len(b.lines)):
                self.repair_unit(b, t, q_prev, best.flip)
            last = np.flatnonzero(tb.ok[body])
            if len(last):
                q_prev = tb.q[body[last[-1]]].copy()
            self._maybe_give_up(b)

    def _maybe_give_up(self, b: Block) -> None:
        """Add block ``b``'s lines with a problem to ``left_out``; :class:`RunAbandoned` when
        ``give_up`` says the run cannot win with them."""
        if self.give_up is None:
            return
        line = self.table.plan.path.line
        for t in range(len(b.lines)):
            if len(b.lines[t]):
                key = (int(b.layer), int(line[b.lines[t][0]]))
                (self.left_out if self.table.has_problem(b.unit(t)) else self.solved).add(key)
        if self.give_up(self.left_out):
            raise RunAbandoned(f"{len(self.left_out)} scan lines left out: the run cannot win", frozenset(self.solved))

    @staticmethod
    def _quick_rows(n: int, stride: int = 16) -> np.ndarray:
        """The poses of :meth:`_quick_ok` among n: every ``stride``-th and the last."""
        return np.unique(np.r_[np.arange(0, n, stride), n - 1])

    def _hopeless(self, Ts: list[np.ndarray]) -> np.ndarray:
        """(V,) variant v (scanner poses ``Ts[v]`` (n_v, 4, 4)) fails :meth:`_quick_ok` from every
        seed: one of its quick poses has no arm configuration (closed form, inside the joint limits)
        free of collisions, and the IK from any seed lands on one of them. All variants at once,
        configuration by configuration, each checked only where no earlier one is free; a variant with
        a pose whose tool alone is too near an obstacle (:meth:`PoseSolver.tool_blocked`) is not checked."""
        sv, V = self.solver, len(Ts)
        if sv.robot.closed_form is None or not V:
            return np.zeros(V, dtype=bool)
        rows = [self._quick_rows(len(T)) for T in Ts]
        quick = np.concatenate([T[r] for T, r in zip(Ts, rows, strict=True)])
        q, valid = sv.robot.solve_all(sv.flange(quick))
        owner = np.repeat(np.arange(V), [len(r) for r in rows])
        free = np.zeros(len(q), dtype=bool)
        alive = np.ones(V, dtype=bool)
        alive[owner[sv.tool_blocked(quick)]] = False  # the tool itself collides: so does every configuration
        for k in range(q.shape[1]):
            ask = valid[:, k] & ~free & alive[owner]
            if ask.any():
                free[ask] = ~sv.check(q[ask, k]).in_collision
            dead = ~free & ~valid[:, k + 1 :].any(axis=1)  # no configuration left to clear the pose
            alive[owner[dead]] = False
        return ~alive

    def _quick_ok(self, T: np.ndarray, seed: np.ndarray, stride: int = 16) -> bool:
        """Cheap rejection: every ``stride``-th pose (and the last) reachable and free."""
        sub = self._quick_rows(len(T), stride)
        ik = self.solver.ik(T[sub], seed)
        if not ik.ok.all():
            return False
        for start in range(0, len(sub), 8):  # a colliding line usually shows it in its first poses
            if self.solver.check(ik.q[start : start + 8]).in_collision.any():
                return False
        return True

    def repair_unit(self, b: Block, t: int, q_block: np.ndarray, flip0: bool) -> None:
        """Repair line t of block b (with its approach / retract) when it has problems: the first
        candidate without any, in order of the smallest change, replaces it; else it stays."""
        self._check_cancelled()
        sv, tb = self.solver, self.table
        idx = b.unit(t)
        if not tb.has_problem(idx):
            return
        current = tb.candidate(idx, flip0)
        q_ref = tb.last_q_before(int(idx[0]), q_block)
        ds, d_max = self._standoff_options(b.layer)
        variants = [(flip0, 0.0), (not flip0, 0.0)]
        variants += [(flip0, d) for d in ds] + [(not flip0, d) for d in ds]
        # a pose no configuration reaches, or none without a collision: no seed clears the variant
        Ts = [tb.variant(idx, flip, d) for flip, d in variants]
        reach = np.split(sv.prefilter(sv.flange(np.concatenate(Ts))), len(Ts))  # one closed-form call
        keep = [v for v, r in enumerate(reach) if not r.any()]
        hopeless = self._hopeless([Ts[v] for v in keep])
        for v in (v for v, h in zip(keep, hopeless, strict=True) if not h):
            (flip, d), T = variants[v], Ts[v]
            for s in sv.seeds(T, q_ref, include_ref=(flip, d) != (flip0, 0.0), order_from=q_ref):
                if not self._quick_ok(T, s):
                    continue
                c = sv.evaluate(idx, T, s, flip, d, q_ref, worth=lambda c: c.n_bad == 0)
                if c is None or c.n_bad:
                    continue
                tb.commit(c)
                changes = []
                if flip != flip0:
                    changes.append("reversed (scanner turned 180 deg about its laser axis)")
                if d:
                    changes.append(
                        f"standoff +{d:.1f} mm (allowed up to +{d_max:.1f} mm: the depth window still "
                        f"holds the layer's occupied heights)"
                    )
                if not changes:
                    changes.append("joints re-seeded from another arm configuration")
                self.updates.append(
                    f"{where(tb.layers, b.layer, b.number(t))}: {' and '.join(changes)} to avoid "
                    f"{current.problem_text(self.opt.max_jump_deg)}"
                )
                return
        tried = ["the other arm configurations", "reversed (180 deg about the laser axis)"]
        if ds:
            tried.append(f"standoff up to +{ds[-1]:.1f} mm, both directions")
        else:
            tried.append(f"no larger standoff fits the depth of field (+{d_max:.1f} mm allowed)")
        self.tried[int(idx[0])] = "tried " + ", ".join(tried) + ": none clears it"
