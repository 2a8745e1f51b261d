"""The FMI layer of torus_fmu: pythonfmu slaves, modelDescription completion, build.

* :mod:`torus_fmu.fmu.base` -- the one shared FMI layer (registration, validation,
  logging, FMU state) that every slave of the project uses, built from
  :mod:`~torus_fmu.fmu.variables` (the ``Var`` declaration),
  :mod:`~torus_fmu.fmu.lifecycle` (the call-state table) and
  :mod:`~torus_fmu.fmu.pythonfmu_compat` (every pythonfmu 0.7 work-around, including the
  exit-time fix); :mod:`~torus_fmu.fmu.status` is the status table, written once.
* :mod:`torus_fmu.fmu.rolling_torus` -- the ``RollingTorus`` co-simulation slave.
* :mod:`torus_fmu.fmu.steering_controller` -- the ``SteeringController`` slave.
* :mod:`torus_fmu.fmu.model_description` -- completes pythonfmu's modelDescription.xml.
* :mod:`torus_fmu.fmu.build` -- the registry of FMUs and the build function.

Nothing here is imported by the physics core. The slaves are not meant to be
imported from the host's ``torus_fmu`` at run time: the build vendors them with
their own copy of the core under a content-hashed package name.
"""
