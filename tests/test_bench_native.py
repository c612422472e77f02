"""The bench's native rows (issue 20 item 8) on small sizes: the targets read as ``ok``/``missed``, and
the C physics step alone, compiled from the native plant FMU's own sources, gives the FMU's final angle
bit for bit (the native floor, the build's ``native-passthrough``, is tested in test_native_fmu). The
full bench is ``ballscrew bench`` (minutes; not in the suite)."""
from __future__ import annotations

import pytest

from ballscrew_cosim.cosim.studies import bench


@pytest.mark.parametrize("value,target,result", [
    (2.5, ">= 2.5", "ok"), (2.499, ">= 2.5", "missed"), (1.3, "<= 1.3", "ok"), (1.31, "<= 1.3", "missed"),
    (7.0, "", ""),
])
def test_a_target_reads_ok_or_missed(value, target, result):
    assert bench._result(value, target) == result


def test_c_physics_alone_is_the_native_fmus_stepper_bit_for_bit(native_plant_fmu, native_plant_file,
                                                               native_controller_file, tmp_path):
    timing = bench._c_physics(native_plant_fmu, native_plant_file, native_controller_file, 1, tmp_path)
    assert "bit-identical to the native FMU's run" in timing.note, timing.note
    assert 0.0 < timing.median_us < 50.0 and timing.steps == 20000

