"""The status codes of the compiled step loop (``kernel.run_steps``, ``batch_kernel.run_steps_batch``;
``stepper.kernel_error`` turns a failure into its exception)."""

from __future__ import annotations

OK = 0
MISS = 1  #: a channel is on a segment without cached columns (info: the segment)
NEWTON_FAIL = 2  #: contact Newton did not converge (info: step, value: residual)
NONFINITE = 3  #: non-finite rail state
SINGULAR = 4  #: singular small matrix (Woodbury capacitance or Newton Jacobian)
LIFT = 5  #: a wheel lost contact in the step (``Loop.lift_stop``; info: step): not a failure
