"""A plain user script (tests/fmu/test_exit.py): fmpy and scipy, both FMUs, several
instances, one of them never freed, and a normal end (``sys.exit(0)``).

    python exit_user_script.py RollingTorus.fmu SteeringController.fmu [STEPS]
"""

import sys

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from scipy.integrate import solve_ivp


def run(path, n_instances, steps, start, output):
    md = read_model_description(path)
    unzip = extract(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slaves = []
    for i in range(n_instances):
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"i{i}")
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.setReal([vr[k] for k in start], list(start.values()))
        s.exitInitializationMode()
        slaves.append(s)
    for k in range(steps):
        for s in slaves:
            s.doStep(k * 0.01, 0.01)
    values = [s.getReal([vr[output]])[0] for s in slaves]
    for s in slaves[:-1]:  # the last instance is never freed
        s.terminate()
        s.freeInstance()
    return values


steps = int(sys.argv[3]) if len(sys.argv) > 3 else 20
print(run(sys.argv[1], 3, steps, {"phi_start": 0.05}, "phi"))
print(run(sys.argv[2], 2, steps, {"phi": 0.02}, "tau_steer"))
print(solve_ivp(lambda t, y: -y, (0.0, 1.0), np.array([1.0])).y[0, -1])
sys.exit(0)
