"""The applications: the ``torus-fmu`` command (:mod:`.cli`), the benchmarks
(:mod:`.bench`), the 3-D viewer (:mod:`.viewer`), the scenario registry and the
documentation build. Nothing below imports this layer."""
