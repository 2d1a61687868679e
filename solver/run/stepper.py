"""The stepper of every track (docs/model.md §6, §11): one contract, one compiled step loop.

:class:`Stepper` holds the state of a :class:`~solver.model.track_model.TrackModel` run and advances it with
:func:`solver.step.kernel.run_steps`, many steps per call. Contract (in the style of scipy's
``OdeSolver``):

* ``step()`` takes one step and returns the new :class:`StepState`; ``advance(n)`` takes up to
  n steps and returns their recorded rows as a :class:`Chunk`;
* ``status`` is "running", "finished" (``n_steps`` reached) or "failed" (then ``message`` says
  why and ``step()`` raises the error: :class:`ContactSolveError`, ``FloatingPointError`` or
  ``numpy.linalg.LinAlgError``); the state stays that of the last completed step;
* counters: ``step_index``, ``newton_iterations``, ``contact_changes``, ``lifts``, ``sub_stepped``, ``segment_solves``.

Around a landing the steps are taken as sub-steps (:class:`~solver.run.landing.LandingSubSteps`).

``engine="reference"`` runs the same loop interpreted (``step_loop.py_func``, calling the
compiled equation functions), for stepping through it in a debugger.
"""

from __future__ import annotations

import numpy as np

from ..jit_frame import Frames
from ..model.track_model import TrackModel
from ..step import kernel as K
from ..step.channels import (
    MODE_NAMES,
    NORMAL,
    Candidates,
    CandidateStore,
    Channels,
    candidates,
    candidates_at,
    classify,
    edge_slope,
    empty_channels,
    rail_deflection,
    slot_law,
    step_end_forces,
)
from ..step.channels import kinematic_compression as _kinematic
from ..step.contact import energy as contact_energy
from ..step.contact import force as contact_force
from ..step.contact import inverse_force
from ..step.contact_newton import ContactSolveError
from ..step.hat import PointLoad, series_compliance
from ..step.hat_state import hat_columns
from ..step.linalg import TINY, segment_columns
from ..step.rows import Rows, map_rows, record
from ..step.statics import static_displacement
from ..step.step_status import LIFT, MISS, NEWTON_FAIL, NONFINITE, OK
from ..step.track_arrays import band_rows, field_ops, field_widths, track_arrays
from ..step.woodbury import WINDOW_TOL, local_dot
from ..validation import check_advance, check_stepper, check_wheel_positions, flag, whole_number
from .landing import LandingSubSteps
from .step_output import ChannelView, Chunk, FieldRows, StepState, chunk_states, max_compression

ENGINES = ("fast", "reference")


class Stepper(LandingSubSteps):
    """Advances a :class:`TrackModel` (module docstring for the contract)."""

    #: A0⁻¹ columns are kept on the rows where some entry exceeds this fraction of the column's peak
    WINDOW_TOL = WINDOW_TOL
    #: bound on the recorded states of one call [float64 values]
    BUFFER_VALUES = 2_000_000
    #: bound on the precomputed channel data of one call [float64 values]
    BLOCK_VALUES = 2_000_000

    def __init__(self, model: TrackModel, start: str | None = None, engine: str = "fast") -> None:
        check_stepper(model, start, engine, ENGINES)
        self.model = m = model
        self.engine = engine
        self._run = K.run_steps if engine == "fast" else K.run_steps_reference
        self._frames = Frames()  # (the bundles that stay are written once, jit_frame)
        self.track = track_arrays(model)
        nw, nr = len(m.wheel_x0), len(m.rails)
        self.n_slots = nw * nr
        self.n_steps = m.base.n_steps
        self.step_index = 0
        self.status, self.message = "running", ""
        self.error: Exception | None = None
        self.segment_solves = 0
        self._columns: tuple | None = None
        self._cand_store = CandidateStore()  #: the blocks' channel data, reused
        n = m.n_dof
        nb = m.fleet.n_bodies
        self.st = K.State(np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(nw), np.zeros(nw), np.zeros(nw),
                          np.zeros(3, dtype=np.int64), np.zeros(nb), np.zeros(nb))
        self.ch = empty_channels(self.n_slots, m.width, n if m.transfer_factors is not None else 0)
        self._loop = K.make_loop(self.track, n, 1, self.n_slots, m.width)
        self.field_ops = field_ops(m)
        self.setup_cache()
        self._landing_setup()
        if (start or m.base.run.start) == "static":
            self._static_start()
        else:
            self._rest_start()
        self.st.y_prev[:] = self.st.y
        self.st.counters[:] = 0
        self._state: StepState | None = None
        if self.substeps > 1 and (start or m.base.run.start) == "rest" and m.base.wheels.initial_lift > 0:
            self._sub_left = self._after_landing  # the wheels start in flight

    # ------------------------------------------------------------------ start
    def _classify_at_start(self) -> Candidates:
        cand = candidates(self.model, np.array([0]))
        classify(self.track, cand, self.ch, self.st, 0)
        return cand

    def _static_start(self) -> None:
        """Every wheel carries its static load W_i in normal contact on one rail: K̃ y = Σ T_i W_i.

        W_i is m_b g + P_b for a lone wheel and the vehicle's own equilibrium share for a vehicle's
        wheel (``solver.model.static_load.static_wheel_loads``); the vehicles' bodies then sit in equilibrium on the
        wheels."""
        m, ch, st, nr = self.model, self.ch, self.st, len(self.model.rails)
        self._classify_at_start()
        carrying = []
        for i in range(len(m.wheel_x0)):
            slots = slice(i * nr, (i + 1) * nr)
            normal = np.nonzero(ch.active[slots] & (ch.mode[slots] == NORMAL))[0]
            if normal.size != 1:
                raise ValueError("run.start='static' needs every wheel on a rail, away from the joint edge; "
                                 "use run.start='rest' for a wheel at the joint")
            carrying.append(i * nr + int(normal[0]))
        W = m.static_wheel_load
        y, amp = static_displacement(m.stiffness, [self._point_load(c) for c in carrying], W)
        st.y[:] = np.where(np.abs(y) >= TINY, y, 0.0)  # no subnormal numbers (linalg.TINY)
        tr = self.track
        for i, c in enumerate(carrying):
            ch.eta[c] = amp[i] if ch.hat_mass[c] > 0 else 0.0  # the inertial hat's amplitude is a DOF
            d = inverse_force(tr.law, ch.coef[c], ch.alpha[c], W[i])
            ch.delta[c] = d
            st.u[i] = rail_deflection(tr, ch, st, c) + series_compliance(ch, c) * W[i] + d - ch.offset[c]
        st.step_force[:] = W
        st.qb[:] = m.fleet.bodies_at(st.u)
        for c in np.nonzero(ch.active)[0]:  # the other rail's edge, in the static state
            if c not in carrying:
                d = _kinematic(tr, ch, st, int(c))
                if d > 0:
                    raise ValueError("run.start='static': the wheel also touches the other rail; use run.start='rest'")
                ch.delta[c] = d
        classify(tr, candidates(m, np.array([0])), ch, st, 0)
        self._start_hats()

    def _start_hats(self) -> None:
        """The inertial hats' columns K⁻¹ k and M⁻¹ m at the start (``hat_state.hat_columns``)."""
        for c in np.nonzero(self.ch.active & (self.ch.hat_mass > 0))[0]:
            hat_columns(self.track, self.ch, int(c), np.zeros(self.model.n_dof))

    def _rest_start(self) -> None:
        """Just touching (or lifted by ``wheels.initial_lift``) where the wheel is closest to the rail;
        vehicle bodies on unstrained suspensions."""
        m, ch, st, nr = self.model, self.ch, self.st, len(self.model.rails)
        self._classify_at_start()
        for i in range(len(m.wheel_x0)):
            kin = [_kinematic(self.track, ch, st, c) for c in range(i * nr, (i + 1) * nr) if ch.active[c]]
            st.u[i] = -m.base.wheels.initial_lift - (max(kin) if kin else 0.0)
        st.qb[:] = m.fleet.bodies_at(st.u, loaded=False)  # suspension unstrained
        self._classify_at_start()
        for c in np.nonzero(ch.active)[0]:
            ch.delta[c] = _kinematic(self.track, ch, st, int(c))
        self._start_hats()

    def _point_load(self, c: int) -> PointLoad:
        """Slot c's channel as a :class:`PointLoad` on global DOFs."""
        ch, tr = self.ch, self.track
        seg = ch.seg[c]
        d = tr.seg_size[seg]
        idx = tr.seg_dofs[seg, :d]
        cm = float(ch.compliance[c])
        n_val = ch.t_local[c, :d] + cm * ch.q_local[c, :d]
        k_hh = float(ch.hat_stiffness[c])
        q = (idx, ch.k_local[c, :d].copy()) if cm > 0 else (idx[:0], np.empty(0))
        m_val = ch.m_local[c, :d].copy() if cm > 0 else np.empty(0)
        return PointLoad(0.0, idx, n_val, *q, 1.0 / k_hh if cm > 0 else 0.0, int(seg), float(ch.x_c[c]), m_val,
                         float(ch.hat_mass[c]))

    # ------------------------------------------------------------------ cached columns
    def setup_cache(self, slots: int | None = None) -> None:
        """An empty cache of ``slots`` segments' columns (default: what this run's wheels need
        at once, and three more)."""
        m = self.model
        n_seg = len(m.segment_bounds)
        whole = isinstance(slots, (int, np.integer)) and not isinstance(slots, bool)
        if slots is not None and not (whole and slots >= 1):
            raise ValueError(f"slots must be an integer >= 1, got {slots!r}")
        if slots is None:
            j0 = np.nonzero(np.isin(np.arange(n_seg), candidates(m, np.array([0])).seg))[0]
            span = int(np.ptp(np.atleast_1d(j0))) if j0.size else 0
            slots = span + 3 + 4 * len(m.edges)
        self.n_cache_slots = int(min(n_seg, slots))
        self._age = np.zeros(self.n_cache_slots, dtype=np.int64)
        self._slot_seg = np.full(self.n_cache_slots, -1, dtype=np.int64)
        self._tick = 0
        slots = self.n_cache_slots
        self.cache = K.SpanCache(np.full(n_seg, -1, dtype=np.int64), np.zeros((slots, 1, m.width)),
                                 np.zeros(slots, dtype=np.int64), np.zeros(slots, dtype=np.int64))

    #: on a miss, the segments the channels will need within this many steps are loaded with it
    LOOK_AHEAD = 64

    def load_segment(self, seg: int, busy: np.ndarray, ahead: np.ndarray | None = None) -> None:
        """Solve Z = A0⁻¹ E_s for segment ``seg`` and for the uncached segments of ``ahead`` (as
        many as the cache holds besides ``busy``, the segments in use), each column by a local
        solve over its window (``linalg.segment_columns``); keep each one's window of rows
        in a cache slot."""
        seg = whole_number("seg", seg, high=len(self.model.segment_bounds) - 1)
        m = self.model
        busy = np.asarray(busy).ravel().tolist()
        want = [int(seg)]
        if ahead is not None:  # (small arrays: Python's sets cost less than numpy's set operations)
            cached = [s for s in self._slot_seg.tolist() if s >= 0]
            skip = {*cached, int(seg)}
            extra = [s for s in dict.fromkeys(ahead[ahead >= 0].tolist()) if s not in skip]  # in the order met
            busy_set = set(busy)
            room = self.n_cache_slots - sum(s in busy_set for s in cached) - 1
            want += extra[: max(0, min(room, 63))]
        keep = set(busy + want)
        if self._columns is None:  # scratch of the column solves, zero between loads
            self._columns = (np.zeros(m.n_dof), np.zeros(m.n_dof), np.zeros((m.n_dof, m.width)))
        r, col, z = self._columns
        for s in want:
            basis = m.segment_dofs[s, : m.segment_size[s]]
            lo, hi = segment_columns(self.track.factor, basis, self.WINDOW_TOL, r, col, z)
            self._store(s, basis, z[lo:hi, : basis.size], lo, keep)
            z[lo:hi] = 0.0
        self.segment_solves += len(want)

    def _store(self, seg: int, basis: np.ndarray, z: np.ndarray, row0: int, busy: set[int]) -> None:
        """Keep the window of segment ``seg``'s columns ``z`` (rows ``row0``, ``row0 + 1``, ...;
        zero elsewhere) in a cache slot (not one of the segments ``busy``)."""
        m, cache = self.model, self.cache
        n = m.n_dof
        az = np.abs(z)
        keep = np.flatnonzero((az > self.WINDOW_TOL * az.max(axis=0)).any(axis=1))
        lo, hi = min(row0 + int(keep[0]), int(basis[0])), max(row0 + int(keep[-1]), int(basis[-1])) + 1
        segs = self._slot_seg.tolist()
        if min(segs) < 0:
            slot = next(s for s, g in enumerate(segs) if g < 0)
        else:  # evict the least recently loaded segment no channel needs now
            age = self._age.tolist()
            slot = min((s for s in range(self.n_cache_slots) if segs[s] not in busy), key=lambda s: age[s])
            cache.slot_of[segs[slot]] = -1
        pool = cache.pool
        if hi - lo > pool.shape[1]:
            grown = np.zeros((self.n_cache_slots, min(n, max(hi - lo, int(1.25 * pool.shape[1]))), m.width))
            grown[:, : pool.shape[1]] = pool
            pool = grown
            self.cache = cache = cache._replace(pool=pool)
        pool[slot, : hi - lo, : len(basis)] = z[lo - row0 : hi - row0]
        pool[slot, : hi - lo, len(basis):] = 0.0
        cache.lo[slot], cache.hi[slot] = lo, hi
        self._slot_seg[slot] = seg
        cache.slot_of[seg] = slot
        self._tick += 1
        self._age[slot] = self._tick

    @property
    def window_rows(self) -> int:
        """Longest cached window [rows]."""
        used = self._slot_seg >= 0
        return int((self.cache.hi - self.cache.lo)[used].max()) if used.any() else 0

    # ------------------------------------------------------------------ stepping
    @property
    def time(self) -> float:
        return self.step_index * self.model.dt

    @property
    def newton_iterations(self) -> int:
        return int(self.st.counters[0])

    @property
    def contact_changes(self) -> int:
        """Channels that appeared, disappeared or changed kind (normal/edge), summed over steps."""
        return int(self.st.counters[1])

    def _rows(self, n_rows: int, keep_states: bool, state_steps: int = 1,
              fields: bool | FieldRows = False) -> Rows:
        """Empty rows; with ``keep_states`` the states are copied on steps that are multiples of
        ``state_steps`` (the observed rows O y on every row); with ``fields`` the field histories
        are recorded too (the grid profiles on the same steps), into ``fields`` if it is a
        :class:`FieldRows` (else into new arrays)."""
        nw, nc, n = len(self.model.wheel_x0), self.n_slots, self.model.n_dof
        # ``rows.record`` writes every field of a row it records, but a hat's segment only for an
        # active channel and the states only on rows that keep them: those are zeros elsewhere
        f = [np.empty((n_rows, nw)) for _ in range(4)]
        ys = n_rows if keep_states else 0
        nb, no = self.model.fleet.n_bodies, self.track.obs_ptr.size - 1
        ro = n_rows if keep_states or fields is not False else 0  # O y, O y_prev: for the sleeper outputs
        return Rows(np.empty(n_rows, dtype=np.int64), *f, np.empty((n_rows, nc)), np.empty((n_rows, nc)),
                      np.empty((n_rows, nc), dtype=np.int64), np.empty((n_rows, nc)),
                      *(np.zeros((n_rows, nc)) for _ in range(3)), np.zeros((ys, n)), np.zeros((ys, n)),
                      np.empty((n_rows, nb)), np.empty((n_rows, nb)), np.empty((ro, no)), np.empty((ro, no)),
                      np.full(n_rows, max(1, state_steps), dtype=np.int64), *self._field_rows(n_rows, fields),
                      self.field_ops)

    def _field_rows(self, n_rows: int, fields: bool | FieldRows) -> FieldRows:
        widths = field_widths(self.model)
        if isinstance(fields, FieldRows):
            for name, a, w in zip(FieldRows._fields, fields, widths, strict=True):
                ok = (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 2 and a.shape[1] == w
                      and a.shape[0] >= n_rows and a.flags.c_contiguous)
                if not ok:
                    raise ValueError(f"fields.{name} must be a C-contiguous float64 array of at least "
                                     f"({n_rows}, {w}), got {getattr(a, 'dtype', type(a).__name__)} "
                                     f"{getattr(a, 'shape', '')}")
            return FieldRows(*(a[:n_rows] for a in fields))
        flag("fields", fields)
        return FieldRows(*(np.empty((n_rows if fields else 0, w)) for w in widths))

    def advance(self, n_steps: int, every: int = 1, keep_states: bool = False, state_every: int = 1,
                fields: bool | FieldRows = False) -> Chunk:
        """Take up to ``n_steps`` steps (fewer at the end or on failure), recording every ``every``-th;
        with ``keep_states``, the states of every ``state_every``-th recorded row as well. With
        ``fields``, the loop also records every field history of a row (``FieldRows``: sleeper
        outputs on every row, the grid profiles on every ``state_every``-th and NaN between), into
        ``fields`` itself if it is a :class:`FieldRows` with room for the rows (written in place)."""
        n_steps, every = check_advance(n_steps, every, keep_states, state_every)
        if self.status != "running":
            raise RuntimeError(f"attempt to step a stepper that has {self.status}")
        n_steps = max(0, min(n_steps, self.n_steps - self.step_index))
        first = self.step_index + 1
        rec_steps = np.arange(-(-first // every) * every, first + n_steps, every)
        rows = self._rows(rec_steps.size, keep_states, every * state_every, fields)
        xs = np.zeros((rec_steps.size, len(self.model.wheel_x0)))
        done = n_rows = 0
        block = max(1, min(4096, self.BLOCK_VALUES // max(1, self.n_slots * self.model.width)))
        err = None
        while done < n_steps and err is None:
            if self._sub_left > 0:  # around a landing: this step as sub-steps
                due = (self.step_index + 1) % every == 0
                status, info, value = self._sub_step(map_rows(rows, lambda v, r=n_rows: v[r:]) if due else None)
                if status != OK:
                    err = kernel_error(status, info, value)
                    break
                done += 1
                if due:
                    xs[n_rows] = self.model.wheel_positions(self.time)
                    n_rows += 1
                continue
            kk = min(block, n_steps - done)
            steps = np.arange(self.step_index + 1, self.step_index + 1 + kk)
            cand = candidates(self.model, steps, self._cand_store)
            k_done, got, status, info, value = self._run_block(cand, map_rows(rows, lambda v, r=n_rows: v[r:]),
                                                               self.step_index, every)
            if got:
                xs[n_rows : n_rows + got] = cand.x[rows.step[n_rows : n_rows + got] - steps[0]]
            n_rows += got
            self.step_index += k_done
            done += k_done
            if status == LIFT:
                self._sub_left = self._after_landing
            elif status != OK:
                err = kernel_error(status, info, value)
        if err is not None:
            self.status, self.message, self.error = "failed", str(err), err
        elif self.step_index >= self.n_steps:
            self.status = "finished"
        if self.status != "running":  # no more blocks
            self.release_scratch()
        out = map_rows(rows, lambda v: v[:n_rows])
        step_end_forces(self.model, xs[:n_rows], out.delta, out.mode, out.force)
        return Chunk(out, xs[:n_rows], err)

    def _run_block(self, cand: Candidates, rows: Rows, step0: int, every: int) -> tuple[int, int, int, int, float]:
        """The compiled loop over the steps of ``cand`` (after step ``step0``; the columns a channel
        misses are solved and the loop goes on): (steps done, rows recorded into ``rows``, status, info,
        value), stopping at a failure or at ``LIFT``."""
        kk = cand.x.shape[0]
        off = n_rows = 0
        while off < kk:
            part = Candidates(*(v[off:] for v in cand))
            sub = map_rows(rows, lambda v, r=n_rows: v[r:])
            frame = self._frames(self.track, self.ch, self.st, self.cache, self._loop)
            k_done, status, got, info, value = self._run(frame, part, sub, kk - off, step0 + off, every)
            n_rows += got
            off += k_done
            if k_done:
                self._state = None
            if status == MISS:
                need = np.concatenate([part.seg[0], self.track.edge_seg])
                self.load_segment(int(info), need[need >= 0], part.seg[: self.LOOK_AHEAD])
                continue
            return off, n_rows, status, info, value
        return off, n_rows, OK, 0, 0.0

    def release_scratch(self) -> None:
        """Let go of the storage reused from block to block (the channel data, the scratch of the
        column solves; the sub-steps' too); a later block allocates it again."""
        self._cand_store = CandidateStore()
        self._columns = None
        self._release_sub_steps()

    def step(self) -> StepState:
        """One step (slow per step: use :meth:`advance` for many); raises on failure."""
        ch = self.advance(1)
        if ch.error is not None:
            raise ch.error
        return self.state

    # ------------------------------------------------------------------ observation
    @property
    def state(self) -> StepState:
        """The current :class:`StepState`."""
        if self._state is None:
            self._state = self._observe()
        return self._state

    def _observe(self) -> StepState:
        return chunk_states(self.model, self.snapshot())[0]

    def snapshot(self, keep_state: bool = True, fields: bool | FieldRows = False) -> Chunk:
        """The current state as a one-row :class:`Chunk` (``rows.record``, as the kernel records;
        ``fields`` as in :meth:`advance`)."""
        flag("keep_state", keep_state)
        rows = self._rows(1, keep_state, 1, fields)
        record(self.track, self.ch, self.st, rows, 0, self.step_index)
        x = self.model.wheel_positions(self.time)[None, :]
        step_end_forces(self.model, x, rows.delta, rows.mode, rows.force)
        return Chunk(rows, x)

    @property
    def y(self) -> np.ndarray:
        """Rail, bar and sleeper displacements (the stepper's own array)."""
        return self.st.y

    @property
    def wheel_u(self) -> np.ndarray:
        """Wheel displacements, down (the stepper's own array)."""
        return self.st.u

    def channels_at(self, x: np.ndarray) -> list[ChannelView]:
        """The channels wheels at positions ``x`` would have in the current state (nothing changes)."""
        x = check_wheel_positions(x, len(self.model.wheel_x0))
        ch = Channels(*(v.copy() for v in self.ch))
        x = np.atleast_2d(x)
        classify(self.track, candidates_at(self.model, x, t=np.full(len(x), self.time)), ch, self.st, 0)
        nr = len(self.model.rails)
        return [ChannelView(int(c) // nr, int(c) % nr, MODE_NAMES[ch.mode[c]],
                            _kinematic(self.track, ch, self.st, int(c))) for c in np.nonzero(ch.active)[0]]

    def edge_slope(self, rail: int) -> float:
        """u'(x_E) at a rail's edge in the current state, the hats included (a diagnostic: the contact's kind
        no longer depends on it, docs/model.md §8)."""
        rail = whole_number("rail", rail, high=len(self.model.rails) - 1)
        return float(edge_slope(self.track, self.ch, self.st, rail))

    @property
    def y_prev(self) -> np.ndarray:
        return self.st.y_prev

    def energy(self, step_law: bool = False) -> float:
        """Discrete total energy (kinetic, strain with the condensed hats, contact, wheel loads, vehicles);
        conserved by the scheme for standing wheels without dashpots (docs/model.md §7–8). A joint's
        contact law is that of the wheels' current positions, or with ``step_law`` the one the
        channels hold (the last step's: its middle's), for the energy balance of a moving wheel
        (docs/model.md §8, "Energy")."""
        m, tr, ch, st = self.model, self.track, self.ch, self.st
        coef, alpha = ch.coef, ch.alpha
        if m.edges and not step_law:
            coef, alpha = (v[0] for v in slot_law(m, m.wheel_positions(self.time)[None, :]))
        y, w = st.y, st.w
        e = 0.5 * w @ (m.mass @ w) + 0.5 * y @ (m.stiffness @ y)
        lone = m.fleet.wheel_veh < 0
        e += float(np.sum((0.5 * m.wheel_mass * st.v**2 - m.wheel_weight * st.u)[lone]))
        e += m.fleet.energy(st.u, st.v, st.qb, st.wb)
        for c in np.nonzero(ch.active)[0]:
            d = ch.delta[c]
            if not np.isfinite(d):  # a channel not yet stepped (as the step takes it: its compression now)
                d = _kinematic(tr, ch, st, int(c))
            e += contact_energy(tr.law, coef[c], alpha[c], d)
            if ch.hat_mass[c] > 0:  # the inertial hat: its rows of the bordered M and K
                seg = ch.seg[c]
                eta, eta_v = ch.eta[c], ch.eta_v[c]
                e += (eta_v * local_dot(tr, seg, ch.m_local[c], w) + 0.5 * ch.hat_mass[c] * eta_v**2
                      + eta * local_dot(tr, seg, ch.k_local[c], y) + 0.5 * ch.hat_stiffness[c] * eta**2)
            elif ch.compliance[c] > 0:
                p = contact_force(tr.law, coef[c], alpha[c], d)
                qy = local_dot(tr, ch.seg[c], ch.q_local[c], y)
                e += 0.5 * ch.compliance[c] * (p * p - qy * qy)
        return float(e)


def kernel_error(status: int, step: int, value: float) -> Exception:
    """The exception of a failure status of the step kernel."""
    if status == NEWTON_FAIL:
        return ContactSolveError(f"contact Newton iteration did not converge at step {step} (residual {value:.3g} m); "
                                 "try a smaller discretisation.dt")
    if status == NONFINITE:
        return FloatingPointError(f"non-finite state at step {step}")
    return np.linalg.LinAlgError(f"singular matrix at step {step}")


__all__ = ["ENGINES", "TINY", "ChannelView", "Chunk", "ContactSolveError", "FieldRows", "StepState", "Stepper",
           "band_rows", "chunk_states", "field_ops", "field_widths", "kernel_error", "max_compression", "track_arrays"]
