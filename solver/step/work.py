"""The scratch arrays of one step's algebra (:class:`Work`; docs/model.md §11), allocated once per
call of the step loop (``kernel.make_scratch``) and shared by the Woodbury correction
(:mod:`solver.step.woodbury`) and the contact Newton (:mod:`solver.step.contact_newton`)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..jit import kernel


class Work(NamedTuple):
    """Scratch arrays of the step algebra, allocated once per kernel call (n_slots channels)."""

    vec: tuple  #: 10 arrays (n_slots,): Newton's tolerances, residuals, trial values, ...
    jac: np.ndarray  #: (n_slots, n_slots) Newton Jacobian
    rhs: np.ndarray  #: (n_slots, 1)
    hats: np.ndarray  #: (n_slots,) int: positions of the channels with a hat
    coef: np.ndarray  #: (width,) one channel's update on its segment's basis
    r0: np.ndarray  #: (n_slots,) right-hand side of the contact equations
    s: np.ndarray  #: (n_slots, n_slots) their compliance matrix S (its band, :func:`woodbury`)
    cnt: np.ndarray  #: (n_slots + 1,) int: the number of hats among the first a channels (``woodbury``), then scratch
    col: np.ndarray  #: (n_slots,) scratch (``band_of``)
    beta: np.ndarray  #: (n_slots,) the hat amplitudes' Woodbury terms, by hat


@kernel(allocates=True)
def make_work(n_slots, width):
    v = (np.empty(n_slots), np.empty(n_slots), np.empty(n_slots), np.empty(n_slots), np.empty(n_slots),
         np.empty(n_slots), np.empty(n_slots), np.empty(n_slots), np.empty(n_slots), np.empty(n_slots))
    return Work(v, np.empty((n_slots, n_slots)), np.empty((n_slots, 1)), np.empty(n_slots, dtype=np.int64),
                np.empty(width), np.empty(n_slots), np.empty((n_slots, n_slots)), np.zeros(n_slots + 1, dtype=np.int64),
                np.empty(n_slots), np.empty(n_slots))
