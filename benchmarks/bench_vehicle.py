"""Vehicle overhead (issue 15): run by hand, not part of the test suite.

    .venv/bin/python benchmarks/bench_vehicle.py

Times the stepping (``Stepper.advance``, compiled, no recorded rows kept beyond the chunk) of the
``koro-table2-car`` passage (a whole car, 4 wheels) against the same 4 wheels as lone wheels on
the same track, each carrying the same static load (m_b g + P_b equal to the car's share), and
prints the ratio. Best of 3 after a warm-up.
"""

from __future__ import annotations

# ruff: noqa: E402  (the BLAS thread count must be set before numpy is imported)
import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import time

from solver import Wheels
from solver.model.presets import koro_table2_car
from solver.model.track_model import TrackModel
from solver.run.stepper import Stepper


def seconds(sc: object) -> float:
    best = float("inf")
    model = TrackModel(sc)
    Stepper(model).advance(50)  # compile / warm up
    for _ in range(3):
        st = Stepper(model)
        t = time.perf_counter()
        st.advance(sc.n_steps, every=sc.n_steps)
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    car = koro_table2_car()
    model = TrackModel(car)
    w = car.wheels
    share = model.static_wheel_load
    lone = car.replace(vehicles=(), wheels=Wheels(positions=w.positions, speed=w.speed, mass=w.mass,
                                                  load=tuple(share - w.mass * car.run.gravity)))
    t_car, t_lone = seconds(car), seconds(lone)
    print(f"{car.n_steps} steps, {car.track.n_sleepers} sleepers, 4 wheels")
    print(f"lone wheels: {t_lone:.3f} s ({1e6 * t_lone / car.n_steps:.1f} µs/step)")
    print(f"car:         {t_car:.3f} s ({1e6 * t_car / car.n_steps:.1f} µs/step)")
    print(f"ratio car / lone wheels: {t_car / t_lone:.3f}")


if __name__ == "__main__":
    main()
