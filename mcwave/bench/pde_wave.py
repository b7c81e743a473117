"""py-pde's WavePDE on mcwave's grid, for `mcwave bench` (section 1): run by the Python of the
separate environment `make bench-pde` builds (.venv-pde), never imported by mcwave.

    .venv-pde/bin/python mcwave/bench/pde_wave.py WIDTH STEPS REPEATS

solves d_tt u = c^2 d_xx u (c = 1) on a periodic 1-D Cartesian grid of WIDTH cells of unit
size with py-pde's fixed-step Runge-Kutta solver (RK4, numba backend) at dt = 0.5 (Courant
number 0.5, as the bench's wave cases; py-pde's Euler solver is unstable for the wave
equation), one realisation, no noise (py-pde has none). Prints one JSON line: the best of
REPEATS timings of STEPS steps as site updates / s (one site of one step), the stepper's
compile time apart, and py-pde's version.
"""
import json
import sys
import time


def main(width, steps, repeats):
    import numpy as np
    import pde

    grid = pde.CartesianGrid([[0.0, float(width)]], [width], periodic=True)
    u = pde.ScalarField(grid, 1.0 + np.random.default_rng(1).random(width))
    eq = pde.WavePDE(speed=1.0, bc="periodic")
    state = eq.get_initial_condition(u)
    dt = 0.5
    solver = pde.RungeKuttaSolver(eq, backend="numba", adaptive=False)
    t = time.perf_counter()
    stepper = solver.make_stepper(state, dt=dt)
    t0 = stepper(state, 0.0, dt)
    compile_s = time.perf_counter() - t
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        t0 = stepper(state, t0, t0 + steps * dt)
        best = min(best, time.perf_counter() - t)
    finite = bool(np.isfinite(state.data).all())
    return {"per_s": width * steps / best, "compile_s": compile_s, "width": width, "steps": steps,
            "solver": "RungeKuttaSolver (RK4, fixed dt = 0.5), numba backend", "finite": finite,
            "py_pde": pde.__version__, "numpy": np.__version__}


if __name__ == "__main__":
    import warnings

    warnings.simplefilter("ignore")
    print(json.dumps(main(*(int(a) for a in sys.argv[1:4]))))
