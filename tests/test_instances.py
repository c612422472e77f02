"""Many instances, many cycles, long runs and separate extractions in one process."""
from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import pytest

from ballscrew_cosim.model.params import PRESETS
from ballscrew_cosim.model.plant import Plant, PlantState
from tests.fmi_helpers import initialized

DUAL = PRESETS["dual-mode"]


def test_200_instances_stay_independent(any_plant):
    """200 live plant instances with different Kr and theta0, stepped in turn, each equal to its own
    stepper run (identical: same code, same arithmetic)."""
    scales = [0.5 + k / 200.0 for k in range(200)]
    instances = [initialized(any_plant, f"many{k}", Kr=DUAL.Kr * s, theta0=DUAL.theta0 * s)
                 for k, s in enumerate(scales)]
    plants = [Plant(DUAL.scaled(Kr=s, theta0=s)) for s in scales]
    states = [PlantState() for _ in scales]
    h = 1e-3
    for k in range(300):
        u = 2.0 * DUAL.breakaway_torque * math.sin(2 * math.pi * 3.0 * k * h)
        for j, inst in enumerate(instances):
            inst.slave.setReal([inst.vr("torque")], [u * scales[j]])
            inst.slave.doStep(k * h, h)
            states[j] = plants[j].advance(states[j], u * scales[j], h)
    for inst, state in zip(instances, states, strict=True):
        assert inst.slave.getReal([inst.vr("theta"), inst.vr("p")]) == [state.theta, state.p]
        inst.slave.terminate()
        inst.free()


def _subprocess(script: str, timeout: float = 300, env: dict | None = None):
    return subprocess.run([sys.executable, "-c", textwrap.dedent(script)], capture_output=True, text=True,
                          timeout=timeout, env=env)


def test_1000_instantiate_step_free_cycles_keep_memory_flat(plant_fmu):
    run = _subprocess(f"""
        import gc
        from ballscrew_cosim.cosim.fmi.fmu import FmuFile
        from tests.fmi_helpers import initialized

        def rss_kb():
            with open("/proc/self/status") as f:
                return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))

        fmu = FmuFile({str(plant_fmu)!r})
        def cycle(k):
            inst = initialized(fmu, f"c{{k}}")
            for j in range(10):
                inst.slave.setReal([inst.vr("torque")], [1e-7])
                inst.slave.doStep(j * 1e-3, 1e-3)
            inst.slave.terminate()
            inst.free()
        for k in range(100):   # warm-up: imports, caches
            cycle(k)
        gc.collect()
        before = rss_kb()
        for k in range(1000):
            cycle(k)
        gc.collect()
        print(rss_kb() - before)
    """)
    assert run.returncode == 0, run.stderr[-2000:]
    growth_kb = int(run.stdout.split()[-1])
    assert growth_kb < 10 * 1024, f"RSS grew by {growth_kb} kB over 1000 cycles"


def test_a_million_steps_keep_the_stick_slip_logic(plant_file):
    """1e6 steps of 10 us through the FMU with a torque crossing breakaway at 2 Hz: |p| <= theta0 at
    every step, the mode alternates, and the end state is the stepper's, exactly."""
    inst = initialized(plant_file, "long_run", Kr=DUAL.Kr, theta0=DUAL.theta0)
    s, h = inst.slave, 1e-5
    vr_u, vr_p, vr_stick = inst.vr("torque"), inst.vr("p"), inst.vr("sticking")
    plant, state = Plant(DUAL), PlantState()
    worst, switches, was = 0.0, 0, True
    for k in range(1_000_000):
        u = 3.0 * DUAL.breakaway_torque * math.sin(2 * math.pi * 2.0 * k * h)
        s.setReal([vr_u], [u])
        s.doStep(k * h, h)
        p = s.getReal([vr_p])[0]
        worst = max(worst, abs(p))
        state = plant.advance(state, u, h)
        if k % 7 == 0:  # not commensurate with the torque period
            sticking = bool(s.getBoolean([vr_stick])[0])
            switches += sticking != was
            was = sticking
    assert worst <= DUAL.theta0
    assert switches >= 40  # 20 periods of the torque: the run really alternates stick and slip
    assert s.getReal([inst.vr("theta"), vr_p]) == [state.theta, state.p]
    s.terminate()
    inst.free()


@pytest.mark.parametrize("repeat", range(24))
def test_separate_extractions_then_live_instances_exit_cleanly(plant_fmu, repeat, child_env):
    """What repeated fmpy.simulate_fmu calls do: 40 instances each from its own extraction, created
    and freed, then 40 live ones. With stock pythonfmu 0.7 this aborted at interpreter exit in about
    half of the runs; with findClass's reference drop balanced, still in about 1 run in 10 on a loaded
    machine (4 of 36, measured), from the double release of the binary's static PyState at exit, which
    the bundled atexit hook now prevents (0 of 36; see fmu_build/slaves/pythonfmu_fixes.py). 24 runs, each
    in its own process; any abnormal exit, at exit time included, fails. The 80 extractions of each
    run (fmpy.extract's, never removed by the child) go to ``child_env``'s folder, removed after it."""
    run = _subprocess(f"""
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        path = {str(plant_fmu)!r}
        md = read_model_description(path)
        def make(name):
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                            modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            fmu.doStep(0.0, 1e-3)
            return fmu
        for k in range(40):
            fmu = make(f"tmp{{k}}")
            fmu.terminate()
            fmu.freeInstance()
        live = [make(f"live{{k}}") for k in range(40)]
        print("ok")
    """, env=child_env)
    assert run.returncode == 0 and run.stdout.strip() == "ok", (run.returncode, run.stderr[-2000:])
