"""Interoperability checks: the FMUs and the SSP run by importers other than the project's master.

``ballscrew interop`` (``make interop``, :mod:`...cli.interop`) builds the FMUs and
``BallScrewSystem.ssp`` into a temporary folder (or takes them from ``--dist DIR``), runs every check
below and prints one line per check: importer, what was run, maximum deviation from the reference,
tolerance, result. Results are ``pass``, ``FAIL``, ``skip`` (a tool is missing) or ``known``: a
difference that comes from the importer's own loop and whose cause the check verifies (see
fmpy.ssp); only ``FAIL`` fails the run.

* **libcosim (FMUs)**: libcosimpy's ``CosimExecution.from_step_size`` with both FMUs, the start values
  of the default scenario (PI+AFF, 400 nm, dual-mode) and the two connections, against the master with
  ``algorithm="jacobi"`` (libcosim's fixed-step algorithm is Jacobi), at every communication step:
  ``x`` and ``torque`` within 1e-9 of their amplitudes.
* **libcosim (start)**: the same with the sine reference, whose torque at t = 0 is not zero, over the
  first 10 ms: the torque the plant applies over step k (libcosim's observed ``plant.torque``) must be
  the master's controller torque at t_(k-1) -- for k = 1 the torque computed *after*
  ``fmi2ExitInitializationMode`` -- so the order of exchange at the start is checked, not assumed.
* **libcosim (SSP)**: ``CosimExecution.from_ssp_file`` on the archive (``SystemStructure.ssd``, preset
  dual-mode, step size from the SSD's OSP annotation) and on the ``table1.ssd`` variant of the
  extracted archive, against the master with the same preset.
* **fmpy.ssp**: ``fmpy.ssp.simulation.simulate_ssp`` on the archive, the SSD's parameter set passed as
  its ``parameter_set`` (it does not apply the SSD's bindings). With the quintic reference it agrees to
  1e-9. With the SSD's rise-return reference it agrees until t = 0.02 s and then differs (``known``):
  it advances ``time += step``, so its communication point there is 0.019999999999999934, and the
  controller samples the reference acceleration on the other side of the jump at the end of the
  first blend for one step. And it starts every connector at 0.0 (``known``, shown with the sine
  reference): the plant's first step runs with torque 0, not u(0).
* **fmpy.simulate_fmu**: the plant FMU alone in fmpy's stock simulator, a piecewise-constant torque
  (a sine of twice the breakaway torque held over each 1 ms step, given as a staircase table), against
  ``model.plant.Plant`` stepped with the same torques and the same step sizes: relative 1e-12.
* **C host**: ``fmi2_host.c`` (in this package), compiled with the system ``cc`` and the FMI 2.0
  headers of the installed fmpy, runs the extracted plant FMU with libpython preloaded; against
  ``model.plant.Plant``: relative 1e-12, and the host must exit 0.

* **the native FMUs** (``native/`` beside the FMUs under test; each row ``skip`` where there are none):
  ``fmpy.validation.validate_fmu`` on both (no problem), ``fmpy.simulate_fmu`` on the plant and libcosim
  on the pair and on ``native/BallScrewSystem.ssp`` (the tolerances above), the C host in an
  environment of ``PATH`` alone, whose process must load the FMU's binary and no library of Python (the
  loader's record, ``LD_DEBUG=libs``) and whose binary needs libc and libm only (``readelf -d``), and
  the FMI Compliance Checker where ``fmuCheck.linux64`` is on PATH (else ``known``: not installed).

pythonfmu FMUs share one interpreter per process, and libcosim and fmpy's simulators extract and
load their own copies: every third-party importer therefore runs in a subprocess of its own
(:mod:`.worker`), so that a crash is a failed check and cannot disturb the FMU instances of the
calling process. The master references run in the calling process.

The modules, one job each:

* :mod:`.files_under_test`: the FMUs and the SSP under test, built into a folder or taken from ``--dist``;
* :mod:`.reference`: the references (the master, ``model.plant.Plant``) and the deviation measures;
* :mod:`.worker`: the subprocess protocol the importers run under;
* :mod:`.libcosim`, :mod:`.fmpy_simulators`, :mod:`.c_host` (with ``fmi2_host.c``): the importer adapters;
* :mod:`.importer_checks`: the checks as data and :func:`~.importer_checks.run_checks`;
* :mod:`.table`: the printed table; ``__main__``: the worker's entry (:mod:`.worker`).

Everything the checks write (extractions, the compiled host, the workers' files) lives in temporary
folders that are removed when the check ends, also when it fails.
"""


class InteropError(Exception):
    """A worker or a tool failed: the message says which and how (exit status, end of stderr)."""
