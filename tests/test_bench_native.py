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



@pytest.mark.parametrize("kind", ["python", "native"])
def test_bench_takes_the_pair_of_its_sweep_and_accuracy_sections(kind, monkeypatch, tmp_path, capsys):
    """``ballscrew bench --fmus`` reaches :func:`bench.run_bench` (the whole bench takes minutes: its
    sections are not run here)."""
    from ballscrew_cosim.cosim.cli.main import main

    seen = {}

    def run_bench(out_dir, repeats, steps, fmus):
        seen.update(out_dir=out_dir, fmus=fmus)
        (out_dir / "bench.md").write_text("# measured\n")
        return {"pair": bench.PAIRS[fmus]}

    monkeypatch.setattr(bench, "run_bench", run_bench)
    assert main(["bench", "--out", str(tmp_path), "--fmus", kind]) == 0
    assert seen == {"out_dir": tmp_path, "fmus": kind} and "# measured" in capsys.readouterr().out


def test_the_ratios_and_the_breakdown_read_the_rows_they_name():
    """Each row of :data:`bench.ROWS` a different median (us): the targets' ratios and the native
    breakdown are the quotients and differences of the rows their names say."""
    medians = {key: 2.0 + i for i, key in enumerate(bench.ROWS)}
    timings = [bench.Timing(f"{prefix} (a row)", medians[key], 0.0, 0.0, 1, "") for key, prefix in bench.ROWS.items()]
    m = bench._medians(timings)
    assert m == medians
    ratio = {name: r["value"] for name, r in bench._ratios(m).items()}
    assert ratio["master over the native floor / native direct floor"] == m["native_master"] / m["native_floor"]
    assert ratio["libcosim / project, native pair"] == m["native_libcosim"] / m["native"]
    assert ratio["ballscrew run end to end, pythonfmu pair / native pair"] == m["end_to_end"] / m["native_end_to_end"]
    lines = bench._where_the_time_goes(m)
    assert f"{m['native_floor'] / bench.FMI_CALLS_PER_FLOOR_STEP:.3f} us" in lines[0]
    assert f"{m['native_master'] - m['native_floor']:.3f} us" in lines[1]
    assert f"{m['native'] - m['native_master']:.3f} us" in lines[2] and f"{m['native_physics']:.3f} us" in lines[2]
    assert f"{m['native_recorded'] - m['native']:.3f} us" in lines[3]
    assert f"{m['native_end_to_end'] - m['native_recorded']:.3f} us" in lines[4]
    with pytest.raises(KeyError, match="no bench row starts with 'C physics alone'"):
        bench._medians([t for t in timings if not t.name.startswith("C physics")])
