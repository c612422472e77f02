"""Small helpers for driving an FMU instance through fmpy in tests."""
from __future__ import annotations

import pytest
from fmpy.fmi1 import FMICallException

from ballscrew_cosim.cosim.fmu import Instance


def initialized(fmu_file, name: str, **params) -> Instance:
    """An instance through setupExperiment / initialization with ``params`` set by name."""
    inst = fmu_file.instantiate(name)
    s = inst.slave
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    if params:
        s.setReal([inst.vr(k) for k in params], [float(v) for v in params.values()])
    s.exitInitializationMode()
    return inst


def refused(call, *args, status: str) -> FMICallException:
    """Assert that an fmpy call fails with ``status`` ('discard', 'fatal', ...) and return the error."""
    with pytest.raises(FMICallException) as info:
        call(*args)
    assert f"({status})" in str(info.value), str(info.value)
    return info.value
