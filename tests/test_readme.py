"""README.md's Python API example runs as written (a user copies it first)."""

from __future__ import annotations

import os
import re

from scipy.integrate import solve_ivp

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _python_block_after(heading: str) -> str:
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    section = text.split(heading, 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_python_api_example_runs_verbatim() -> None:
    namespace: dict = {}
    exec(compile(_python_block_after("## Python API"), "README.md", "exec"), namespace)
    sim, freqs = namespace["sim"], namespace["freqs"]
    assert sim.t == 1e5 and sim.integrator.Omega == 2e-4
    # The particle started on a guiding centre of the first frequencies; under the
    # Keplerian ones that replaced them it epicycles.  Independent truth: Hill's
    # equations (Omega = kappa = 2e-4 rad/s) integrated by scipy to 1e-12.
    Om = 2e-4
    def hill(t, s):
        x, y, vx, vy = s
        return [vx, vy, 2 * Om * vy + 3 * Om**2 * x, -2 * Om * vx]
    ref = solve_ivp(hill, (0.0, 1e5), [10.0, 0.0, 0.0, freqs.Psi * 10.0], method="DOP853",
                    rtol=1e-12, atol=1e-12).y[:, -1]
    p = sim.particles[0]
    # ghill's drift is exact for a free particle: round-off of ~4e4 steps of a 10 m orbit.
    # y is compared modulo the 300 m periodic box (REBOUND wraps it).
    dy = (p.y - ref[1] + 150.0) % 300.0 - 150.0
    assert abs(p.x - ref[0]) < 1e-7 and abs(dy) < 1e-6
