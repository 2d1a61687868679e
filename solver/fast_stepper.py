"""Fast path: the reference step (``stepper.py``) run many steps per call in compiled code.

:class:`FastStepper` holds the same state as :class:`~solver.stepper.Stepper` (it starts from
one: static or rest start are the reference's own) and advances it with
:func:`solver.kernel.run_steps`. What the kernel needs beyond the constant matrices:

* the wheels' load data for a block of steps (span, N and hat q on the span's DOFs, hat
  compliance, irregularity), built here vectorised with the same formulas as
  :class:`~solver.hat.HatBuilder`;
* for every span a wheel is on, the columns Z_s = A0⁻¹ E_s on the span's DOFs, solved once
  (LAPACK ``dpbtrs``) when a wheel first needs them and kept in a small pool of slots,
  restricted to the rows where some entry exceeds ``WINDOW_TOL`` times its column's
  largest. A0⁻¹ decays exponentially away from the span (by ~10⁻⁴ per span at the default
  Δt), so the window is a few spans long and the per-step cost of the wheels does not grow
  with the track; at very large Δt the window grows to the whole track and results are
  still exact. Truncation below 2⁻⁶⁰ of a column's peak is far below round-off.

Results agree with the reference path to round-off (``tests/test_fast_path.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

from . import kernel as K
from .contact import HertzContact, LinearContact
from .elements import gauss_legendre
from .model import TrackModel, tdot
from .result import Result
from .stepper import ContactSolveError, Stepper, StepState


@dataclass
class Chunk:
    """What one :meth:`FastStepper.advance` recorded (rows at steps divisible by ``every``)."""

    steps: np.ndarray  #: (R,) step index of each row
    wheel_x: np.ndarray  #: (R, nw)
    wrec: np.ndarray  #: (R, len(kernel.REC_FIELDS), nw)
    span: np.ndarray  #: (R, nw) span of each wheel
    x_c: np.ndarray  #: (R, nw) position inside the span
    has_hat: np.ndarray  #: (R, nw)
    y: np.ndarray | None  #: (R, n) rail/sleeper state, with record_y
    y_prev: np.ndarray | None
    error: Exception | None = None

    @property
    def n_rows(self) -> int:
        return len(self.steps)

    def field(self, name: str) -> np.ndarray:
        return self.wrec[:, K.REC_FIELDS.index(name), :]


@dataclass
class _Loads:
    span: np.ndarray
    nloc: np.ndarray
    qloc: np.ndarray
    cmpl: np.ndarray
    irr: np.ndarray
    x: np.ndarray
    x_c: np.ndarray


class FastStepper:
    """Compiled stepping of a :class:`TrackModel`, numerically the reference :class:`Stepper`."""

    WINDOW_TOL = 2.0**-60
    #: bound on (DOFs × steps) of one kernel call (keeps the precomputed load blocks small)
    CALL_WORK = 2_000_000
    #: bound on the recorded rail states of one call [float64 values]
    BUFFER_VALUES = 2_000_000

    @staticmethod
    def supports(model: object) -> bool:
        """The kernel covers the continuous track (:class:`TrackModel`) with Hertz or linear contact."""
        return type(model) is TrackModel and type(model.law) in (HertzContact, LinearContact)

    def __init__(self, model: TrackModel, start: str | None = None) -> None:
        if not self.supports(model):
            raise NotImplementedError("the fast path covers TrackModel with Hertz or linear contact only")
        self.model = m = model
        sc = m.scenario
        self.reference_start = ref = Stepper(model, start)
        self.y, self.w, self.y_prev = (np.where(np.abs(v) >= K.TINY, v, 0.0) for v in (ref.y, ref.w, ref.y_prev))
        self.wheel_u, self.wheel_v = ref.wheel_u.copy(), ref.wheel_v.copy()
        self.compression, self.step_force = ref.compression.copy(), ref.step_force.copy()
        self.step_index = 0
        self._counters = np.zeros(1, dtype=np.int64)
        self._state: StepState | None = ref.state
        self._law = {"linear": K.LINEAR, "hertz": K.HERTZ}[sc.contact.law]
        self._kc = float(sc.contact.stiffness)
        self._mb = np.ascontiguousarray(m.wheel_mass, dtype=float)
        self._wt = np.ascontiguousarray(m.wheel_weight, dtype=float)
        dt = m.dt
        self._setup_matrices(dt)
        self._setup_spans()
        n = m.mesh.n_dof
        self._rhs, self._z, self._dy = np.zeros(n), np.zeros(n), np.zeros(n)
        # Z pool: enough slots for every span between the rearmost and the foremost wheel
        j0 = self._span_of(m.wheel_x0)
        self.n_slots = int(min(self.n_spans, j0.max() - j0.min() + 3))
        self._span_slot = np.full(self.n_spans, -1, dtype=np.int64)
        self._slot_span = np.full(self.n_slots, -1, dtype=np.int64)
        self._zlo = np.zeros(self.n_slots, dtype=np.int64)
        self._zhi = np.zeros(self.n_slots, dtype=np.int64)
        self._zpool = np.zeros((self.n_slots, 1, self.dmax))
        self._slot_age = np.zeros(self.n_slots, dtype=np.int64)
        self._tick = 0
        self.span_solves = 0
        for j in np.unique(j0):
            self._load_span(int(j), j0)

    # ------------------------------------------------------------------ setup
    def _setup_matrices(self, dt: float) -> None:
        mats = self.model.matrices
        half = 0.5 * dt * dt
        kk = sp.csr_matrix(mats.stiffness, copy=True)
        kk.sort_indices()
        self._indptr = kk.indptr.astype(np.int64)
        self._indices = kk.indices.astype(np.int64)
        self._ak = half * kk.data
        cc = sp.coo_matrix(mats.damping)
        nz = cc.data != 0.0
        self._c_row, self._c_col = cc.row[nz].astype(np.int64), cc.col[nz].astype(np.int64)
        self._c_val = half * cc.data[nz]
        self._cb = cb = self.model.step_factor._cb  # LAPACK upper band factor of A0: cb[b + i - j, j] = U[i, j]
        b, n = cb.shape[0] - 1, cb.shape[1]
        self._dinv = 1.0 / cb[b]
        self._lo = np.ascontiguousarray(cb[:b].T)  # lo[j, k] = U[j - b + k, j]
        up = np.zeros((n, b))
        for k in range(b):  # up[i, k] = U[i, i + 1 + k]
            up[: n - 1 - k, k] = cb[b - 1 - k, 1 + k :]
        self._up = up

    def _setup_spans(self) -> None:
        """Segment-local DOF bases (hat segments: sleeper spans and overhangs, ``RailMesh``)."""
        mesh = self.model.mesh
        first, count = mesh.segment_first_element, mesh.segment_n_elements
        self.n_spans = ns = len(mesh.segment_bounds)
        bases, locals_ = [], []
        for j in range(ns):
            d = mesh.elem_dofs[first[j] : first[j] + count[j]]
            basis = np.unique(d).astype(np.int64)
            bases.append(basis)
            locals_.append(np.searchsorted(basis, d))
        self.dmax = max(len(b) for b in bases)
        self._sdn = np.array([len(b) for b in bases], dtype=np.int64)
        self._sdofs = np.zeros((ns, self.dmax), dtype=np.int64)
        for j, b in enumerate(bases):
            self._sdofs[j, : len(b)] = b
            self._sdofs[j, len(b):] = b[-1]
        self._elem_local = np.zeros((ns, int(count.max()), mesh.elem_dofs.shape[1]), dtype=np.int64)
        for j, loc in enumerate(locals_):
            self._elem_local[j, : len(loc)] = loc
        self._bases = bases
        self._seg_first = np.asarray(first, dtype=np.int64)
        self._seg_count = np.asarray(count, dtype=np.int64)

    def _span_of(self, x: np.ndarray) -> np.ndarray:
        """Hat segment of each x (RailMesh.segment_of, vectorised)."""
        sb = self.model.mesh.segment_bounds
        j = np.searchsorted(sb[:, 0], x, side="right") - 1
        return np.clip(j, 0, len(sb) - 1)

    # ------------------------------------------------------------------ span columns
    def _load_span(self, j: int, busy: np.ndarray) -> None:
        """Solve Z = A0⁻¹ E_j, window it and store it in a slot."""
        n = self.model.mesh.n_dof
        basis = self._bases[j]
        e = np.zeros((n, len(basis)), order="F")
        e[basis, np.arange(len(basis))] = 1.0
        z, info = lapack.dpbtrs(self._cb, e, lower=0)
        if info != 0:  # pragma: no cover
            raise ValueError(f"dpbtrs failed with info={info}")
        self.span_solves += 1
        big = np.abs(z).max(axis=0)
        keep = np.nonzero(np.any(np.abs(z) > self.WINDOW_TOL * big[None, :], axis=1))[0]
        lo, hi = int(min(keep[0], basis[0])), int(max(keep[-1], basis[-1])) + 1
        free = np.nonzero(self._slot_span < 0)[0]
        if free.size:
            slot = int(free[0])
        else:  # evict the least recently loaded span no wheel is on
            busy_set = set(np.asarray(busy).ravel().tolist())
            cand = [s for s in range(self.n_slots) if int(self._slot_span[s]) not in busy_set]
            slot = min(cand, key=lambda s: self._slot_age[s])
            self._span_slot[self._slot_span[slot]] = -1
        if hi - lo > self._zpool.shape[1]:
            cap = min(n, max(hi - lo, int(1.25 * self._zpool.shape[1])))
            pool = np.zeros((self.n_slots, cap, self.dmax))
            pool[:, : self._zpool.shape[1]] = self._zpool
            self._zpool = pool
        self._zpool[slot, : hi - lo, : len(basis)] = z[lo:hi]
        self._zpool[slot, : hi - lo, len(basis):] = 0.0
        self._zlo[slot], self._zhi[slot] = lo, hi
        self._slot_span[slot] = j
        self._span_slot[j] = slot
        self._tick += 1
        self._slot_age[slot] = self._tick

    @property
    def window_rows(self) -> int:
        """Longest cached window [rows]."""
        used = self._slot_span >= 0
        return int((self._zhi - self._zlo)[used].max()) if used.any() else 0

    # ------------------------------------------------------------------ loads
    def _loads(self, steps: np.ndarray) -> _Loads:
        """Load data of every wheel at the given steps (HatBuilder.at, vectorised)."""
        m = self.model
        mesh, el = m.mesh, m.mesh.element
        t = steps * m.dt
        xw = m.wheel_x0[None, :] + m.scenario.wheels.speed * t[:, None]
        kk, nw = xw.shape
        x = xw.ravel()
        r = x.size
        e, xi = mesh.locate(x)
        he = mesh.element_length[e]
        nv = np.empty((r, el.u_slice.stop - el.u_slice.start))
        for hh in np.unique(he):
            sel = he == hh
            nv[sel] = el.deflection_shape(xi[sel], float(hh))[0]
        j = self._span_of(x)
        sb = mesh.segment_bounds
        a = sb[j, 0]
        L0 = sb[j, 1] - a
        xc = x - a
        nloc = np.zeros((r, self.dmax))
        k_in = e - self._seg_first[j]
        inside = (k_in >= 0) & (k_in < self._seg_count[j])
        rows = np.nonzero(inside)[0]
        nloc[rows[:, None], self._elem_local[j[rows], k_in[rows]][:, el.u_slice]] = nv[rows]
        for ri in np.nonzero(~inside)[0]:  # pragma: no cover - segments cover the rail
            g = mesh.elem_dofs[e[ri], el.u_slice]
            basis = self._bases[j[ri]]
            loc = np.minimum(np.searchsorted(basis, g), len(basis) - 1)
            ok = basis[loc] == g
            if np.any(~ok & (nv[ri] != 0.0)):
                raise RuntimeError(f"fast path: wheel at x={x[ri]} outside its hat segment")
            nloc[ri, loc[ok]] = nv[ri][ok]
        qloc = np.zeros((r, self.dmax))
        cmpl = np.zeros(r)
        hb = m.hats
        on = hb.ON_SLEEPER
        if hb.with_hat:
            hat = ~((xc <= on * L0) | (L0 - xc <= on * L0))
            for jj in np.unique(j[hat]):  # HatBuilder.at, one segment at a time
                hr = np.nonzero(hat & (j == jj))[0]
                h, full, n_e = hb._h[jj], hb._full[jj], int(self._seg_count[jj])
                xch, L0h = xc[hr], L0[hr]
                kh = np.minimum((xch // h).astype(np.int64), n_e - 1)
                xik = xch - kh * h
                wl, wr = 1.0 / xch, -1.0 / (L0h - xch)
                part = self._shear_integral(xik, h)
                coef = np.where(np.arange(n_e)[None, :] < kh[:, None], wl[:, None], wr[:, None])
                vals = coef[:, :, None] * full[None, None, :]
                ar = np.arange(hr.size)
                vals[ar, kh] = wl[:, None] * part + wr[:, None] * (full[None, :] - part)
                q = np.zeros((hr.size, self.dmax))
                loc = np.broadcast_to(self._elem_local[jj, :n_e], vals.shape)
                np.add.at(q, (np.broadcast_to(ar[:, None, None], vals.shape), loc), vals)
                qloc[hr] = hb.GAK * q
                cmpl[hr] = 1.0 / (hb.GAK * (wl - wr))
        irr = m.irregularity(x)
        shp = (kk, nw)
        return _Loads(
            span=j.reshape(shp).astype(np.int64),
            nloc=nloc.reshape(kk, nw, self.dmax),
            qloc=qloc.reshape(kk, nw, self.dmax),
            cmpl=cmpl.reshape(shp),
            irr=np.ascontiguousarray(irr.reshape(shp), dtype=float),
            x=xw,
            x_c=xc.reshape(shp),
        )

    def _shear_integral(self, xi: np.ndarray, h: float) -> np.ndarray:
        """∫_0^ξ B(x) dx for many ξ (BeamElement.shear_strain_integral, vectorised)."""
        el = self.model.mesh.element
        xg, wg = gauss_legendre(el.quadrature_order)
        pts = 0.0 + xi[:, None] * xg[None, :]
        b = el.shear_strain_operator(pts.ravel(), h).reshape(xi.size, xg.size, el.n_dof)
        acc = wg[0] * b[:, 0, :]
        for g in range(1, xg.size):  # elementwise: the same bits whatever the block
            acc = acc + wg[g] * b[:, g, :]
        out = xi[:, None] * acc
        out[xi <= 0.0] = 0.0
        return out

    # ------------------------------------------------------------------ stepping
    @property
    def time(self) -> float:
        return self.step_index * self.model.dt

    @property
    def newton_iterations(self) -> int:
        return int(self._counters[0])

    def advance(self, n_steps: int, every: int = 1, record_y: bool = False) -> Chunk:
        """Run ``n_steps`` steps (fewer on failure: ``chunk.error``), recording every ``every``-th."""
        m = self.model
        n, nw = m.mesh.n_dof, m.scenario.wheels.n
        first = self.step_index + 1
        rec_steps = np.arange(-(-first // every) * every, first + n_steps, every, dtype=np.int64)
        n_rec = rec_steps.size
        nf = len(K.REC_FIELDS)
        wrec = np.zeros((n_rec, nf, nw))
        ybuf = np.zeros((n_rec, n)) if record_y else np.zeros((1, 1))
        ypbuf = np.zeros((n_rec, n)) if record_y else np.zeros((1, 1))
        spans = np.zeros((n_rec, nw), dtype=np.int64)
        xs = np.zeros((n_rec, nw))
        xcs = np.zeros((n_rec, nw))
        hats = np.zeros((n_rec, nw), dtype=bool)
        rows = 0
        done = 0
        err: Exception | None = None
        block = max(1, self.CALL_WORK // max(n, 1))
        while done < n_steps and err is None:
            kk = min(block, n_steps - done)
            steps = np.arange(self.step_index + 1, self.step_index + 1 + kk, dtype=np.int64)
            ld = self._loads(steps)
            off = 0
            while off < kk:
                res = K.run_steps(
                    kk - off, m.dt, self._law, self._kc,
                    self._indptr, self._indices, self._ak, self._c_row, self._c_col, self._c_val,
                    self._lo, self._up, self._dinv,
                    self.y, self.w, self.y_prev, self.wheel_u, self.wheel_v, self.compression, self.step_force,
                    ld.span[off:], ld.nloc[off:], ld.qloc[off:], ld.cmpl[off:], ld.irr[off:],
                    self._sdofs, self._sdn, self._span_slot, self._zpool, self._zlo, self._zhi,
                    self._mb, self._wt, self.step_index, every, record_y, ybuf[rows:] if record_y else ybuf,
                    ypbuf[rows:] if record_y else ypbuf, wrec[rows:],
                    self._counters, self._rhs, self._z, self._dy,
                )
                n_done, status, n_rows, info, value = res
                # bookkeeping of the recorded rows of this call
                if n_rows:
                    st = rec_steps[rows : rows + n_rows]
                    li = st - steps[0]
                    spans[rows : rows + n_rows] = ld.span[li]
                    xs[rows : rows + n_rows] = ld.x[li]
                    xcs[rows : rows + n_rows] = ld.x_c[li]
                    hats[rows : rows + n_rows] = ld.cmpl[li] > 0.0
                rows += n_rows
                off += n_done
                self.step_index += n_done
                done += n_done
                if n_done:
                    self._state = None
                if status == K.OK:
                    break
                if status == K.MISS:
                    self._load_span(int(info), ld.span[off])
                    continue
                err = kernel_error(status, info, value)
                break
        return Chunk(
            steps=rec_steps[:rows], wheel_x=xs[:rows], wrec=wrec[:rows], span=spans[:rows], x_c=xcs[:rows],
            has_hat=hats[:rows], y=ybuf[:rows] if record_y else None, y_prev=ypbuf[:rows] if record_y else None,
            error=err,
        )

    def step(self) -> StepState:
        """One step (slow per step: use :meth:`advance` for many); raises on failure."""
        ch = self.advance(1)
        if ch.error is not None:
            raise ch.error
        self._state = chunk_states(self.model, ch)[-1]
        return self._state

    @property
    def loads(self):
        return self.model.loads_at(self.model.wheel_positions(self.time))

    @property
    def state(self) -> StepState:
        """The current :class:`StepState` (built on demand with the reference formulas)."""
        if self._state is None:
            m = self.model
            loads = self.loads
            p = m.law.force(self.compression)
            self._state = StepState(
                step=self.step_index, time=self.time, wheel_x=m.wheel_positions(self.time), contact_force=p,
                step_force=self.step_force.copy(), compression=self.compression.copy(),
                wheel_u=self.wheel_u.copy(), wheel_v=self.wheel_v.copy(),
                rail_u_under_wheel=np.array([tdot(ld, self.y) + ld.compliance * pi for ld, pi in zip(loads, p,
                                                                                                  strict=True)]),
                hat_amplitude=np.array([ld.compliance * (pi - ld.q_val @ self.y[ld.q_idx]) if ld.has_hat else 0.0
                                        for ld, pi in zip(loads, p, strict=True)]),
            )
        return self._state


def chunk_states(model: TrackModel, ch: Chunk) -> list[StepState]:
    """The recorded rows of a chunk as :class:`StepState` objects."""
    dt = model.dt
    f = {name: ch.field(name) for name in K.REC_FIELDS}
    return [
        StepState(
            step=int(s), time=int(s) * dt, wheel_x=ch.wheel_x[r], contact_force=f["contact_force"][r],
            step_force=f["step_force"][r], compression=f["compression"][r], wheel_u=f["wheel_u"][r],
            wheel_v=f["wheel_v"][r], rail_u_under_wheel=f["rail_u_under_wheel"][r],
            hat_amplitude=f["hat_amplitude"][r],
        )
        for r, s in enumerate(ch.steps)
    ]


def record_chunk(model: TrackModel, res: Result, row: int, ch: Chunk) -> int:
    """Write a chunk's rows into ``res`` from ``row`` on (as Simulation._record); returns the next row."""
    nr = ch.n_rows
    if nr == 0:
        return row
    sl = slice(row, row + nr)
    mesh = model.mesh
    y, yp = ch.y, ch.y_prev
    res.step[sl] = ch.steps
    res.time[sl] = ch.steps * model.dt
    res.wheel_x[sl] = ch.wheel_x
    res.contact_force[sl] = ch.field("contact_force")
    res.compression[sl] = ch.field("compression")
    res.wheel_u[sl] = ch.field("wheel_u")
    res.rail_u_under_wheel[sl] = ch.field("rail_u_under_wheel")
    sd = mesh.sleeper_dof
    fixed = sd < 0
    rail = mesh.u_dof[mesh.sleeper_node]

    def sleeper_u(v: np.ndarray) -> np.ndarray:
        return np.where(fixed[None, :], 0.0, v[:, np.maximum(sd, 0)])

    s_new, s_old = sleeper_u(y), sleeper_u(yp)
    res.sleeper_u[sl] = s_new
    pad = model.voigt(model.k_pad, model.c_pad, y[:, rail] - s_new, yp[:, rail] - s_old)
    res.pad_force[sl] = pad
    res.support_force[sl] = np.where(fixed[None, :], pad, model.voigt(model.k_sup, model.c_sup, s_new, s_old))
    samp = model.sampler
    yt = np.ascontiguousarray(y.T)
    u = np.asarray(samp.su @ yt).T.copy()
    xg = samp.x
    amp = ch.field("hat_amplitude")
    sb = mesh.segment_bounds
    for i in range(ch.wheel_x.shape[1]):
        rr = np.nonzero(ch.has_hat[:, i])[0]
        if rr.size == 0:
            continue
        for seg in np.unique(ch.span[rr, i]):  # hat_shape on the grid points of its segment only
            r2 = rr[ch.span[rr, i] == seg]
            a, b = sb[seg]
            g0, g1 = np.searchsorted(xg, a, side="left"), np.searchsorted(xg, b, side="right")
            if g1 <= g0:
                continue
            span_len = b - a
            xc = ch.x_c[r2, i][:, None]
            s = xg[None, g0:g1] - a
            left = (s >= 0) & (s <= xc)
            right = (s > xc) & (s <= span_len)
            with np.errstate(divide="ignore", invalid="ignore"):
                wv = np.where(left, s / xc, np.where(right, (span_len - s) / (span_len - xc), 0.0))
            u[r2, g0:g1] += amp[r2, i][:, None] * wv
    res.rail_u[sl] = u
    res.rail_psi[sl] = np.asarray(samp.spsi @ yt).T
    return row + nr


def kernel_error(status: int, step: int, value: float) -> Exception:
    """The exception of a compiled engine's failure status (the reference steppers raise the same)."""
    if status == K.NEWTON_FAIL:
        return ContactSolveError(
            f"contact Newton iteration did not converge at step {step} "
            f"(residual {value:.3g} m); try a smaller discretisation.dt"
        )
    if status == K.NONFINITE:
        return FloatingPointError(f"non-finite state at step {step}")
    return np.linalg.LinAlgError(f"singular matrix at step {step}")
