"""``torus-fmu bench``: every benchmark section (:mod:`.suite`), the timing they share
(:mod:`.timing`), the native FMUs' (:mod:`.native_speed`), the sweeps' (:mod:`.sweep_rates`)
and the viewer's (:mod:`.viewer_frames`) sections, and the stress runs (:mod:`.stress`)."""
