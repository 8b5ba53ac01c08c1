"""Did a launch complete its steps? The check for a driver that cuts loops short.

Mesa's llvmpipe (lavapipe) ends every loop of a shader invocation once the invocation has
made 65535 loop iterations in all, counting every loop together
(``scripts/lavapipe_loop_limit.py``): past that each loop runs its body at most once more
and exits, silently. The ensemble kernel ends each launch with :func:`completed_function`,
and the launcher reruns a launch cut short in halves (docs/architecture.md, "GPU
backends").

The check needs a loop the compiler keeps as a loop. A loop whose trip count the shader
compiler can bound (one that ``break``-s at its second lap, say) is unrolled by Mesa's NIR
before llvmpipe adds its limit, so it always makes its laps and never sees the cut: that
form missed a cut in the last step of a launch (the fe-discrete default mesh with Newmark on
lavapipe, 7 steps per launch, diverged to 1e113 and was flagged unstable). A loop over
``count + 1`` laps with no ``break`` has a trip count known only at run time, so it stays
a loop, and once the limit is spent it makes one lap instead of ``count + 1``.
"""

# No `from __future__ import annotations`: Taichi reads the annotations at run time.

from typing import Any


def completed_function(ti: Any, limited: bool, fp: Any) -> Any:
    """``completed(count, ran)``: the steps a launch completed (a scalar of the kernel's
    float type ``fp``, ``ti.f64`` or ``ti.f32``), ``count``, or ``-1.0`` where a driver with
    a shared loop limit (``limited``) cut the launch short; ``ran`` is the time loop's own
    count of its laps (only read where ``limited``)."""

    @ti.func
    def completed(count, ran):
        done = ti.cast(count, fp)
        if ti.static(limited):
            # count + 1 laps with no break: a run-time trip count, so no compiler unrolls it
            laps = 0
            for _ in range(count + 1):
                laps = laps + 1
            if laps != count + 1 or ran != count:
                done = -1.0
        return done

    return completed
