"""Reproduction of the paper's "Discussion of results": every experiment, through the FMUs.

:func:`run_paper` runs, for each preset named, every closed-loop experiment of the paper with the
plant and controller FMUs and the fmpy master (:func:`...loop.scenario.run_scenario`; one
:class:`~...fmi.fmu.FmuFile` per FMU for the whole report), writes one PNG per figure, the CSV of every
run and ``report.md`` with the metrics and, for each of the four claims of ``NOTES.md``, a verdict
computed by the criteria fixed in :mod:`.criteria` (:data:`~.criteria.CRITERIA`: the thresholds suggested
in the issue plus the 0.1 % equality floor, fixed before the reproduction was run and not tuned to make a
claim hold). :func:`reproduce` returns the same as data (:class:`~.criteria.PaperResult`, with the
:class:`Claim` verdicts), which the tests assert on.

Experiments per preset (trajectory ``rise-return``, ``time_scale`` 1 s, stop time 4 s):

* PI (Kc = 125 N.m/rad, tau = 0.05, Eq. 6 as written) at 25 nm and at 400 nm (same gains; claim 1);
  PI re-tuned for 400 nm (Figure 5): the Kc of :data:`RETUNE_KC` with the smallest RMS error at 400 nm;
* PI+FF (Eq. 14 micro coefficients, Gamma = 0): Kc = 125 at 25 nm, Kc = 1800 at 400 nm;
* PI+AFF, Kc = 125, tau = 0.05 at both amplitudes, adaptation gains
  ``adaptation_gains(design, amplitude, rate)`` with the rate chosen by :func:`choose_rate` from the
  sweep over :data:`RATES` (at 25 and 400 nm);
* PI+AFF with the plant's Kr, theta0 or Br at 70 % of the design value, the controller at the design
  values (Figures 6-9 and the Br remark), at 25 and 400 nm.

Modules, one job each:

* :mod:`.criteria`: the constants and criteria, the result types, the metrics of a run and the rules
  (rate, re-tuned Kc, the claims);
* :mod:`.runs`: running the experiments (:func:`reproduce`, :func:`run_paper`) and writing the CSVs;
* :mod:`.figures`: the PNGs;
* :mod:`.uncertainty`: the numerical uncertainty of every number (each run again at half the step,
  ``reproduce(..., check=True)``, as ``ballscrew paper`` runs it) and whether each verdict survives it;
* :mod:`.report`: ``report.md``.

The ``ballscrew paper`` command is :mod:`...cli.paper`.
"""
from .criteria import (
           CLAIM_TEXT,
           EQUAL_FLOOR,
           POOR,
           RATES,
           RETUNE_KC,
           Claim,
           SweepPoint,
           choose_rate,
           judge_claims,
           run_metrics,
)
from .runs import reproduce, run_paper, total_steps

__all__ = ["CLAIM_TEXT", "EQUAL_FLOOR", "POOR", "RATES", "RETUNE_KC", "Claim", "SweepPoint",
           "choose_rate", "judge_claims", "reproduce", "run_metrics", "run_paper", "total_steps"]
