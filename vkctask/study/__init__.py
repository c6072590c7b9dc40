"""Studies: many runs of a spec over axes of overrides, on local processes or Dask.

>>> from vkctask.study import load_study, plan_study, run_study, make_executor
>>> loaded = load_study("studies/fig4_amplitude.yaml")  # doctest: +SKIP
>>> plan = plan_study(loaded, "sweeps/fig4_amplitude")  # doctest: +SKIP
>>> result = run_study(plan, make_executor("local", workers=2))  # doctest: +SKIP

The study file (:mod:`~vkctask.study.models`) is validated like a spec, with located errors
(:mod:`~vkctask.study.loader`); :mod:`~vkctask.study.plan` names each run and derives its seed
from its overrides; :mod:`~vkctask.study.worker` does one run and writes its metrics file;
:mod:`~vkctask.study.executors` run the workers; :mod:`~vkctask.study.summary` streams the
table. See ``docs/study.md``.
"""

from vkctask.study.executors import DaskExecutor, Executor, LocalExecutor, make_executor
from vkctask.study.loader import CliOptions, LoadedStudy, is_study_file, load_study, study_from_spec
from vkctask.study.models import DEFAULT_METRICS, Study
from vkctask.study.plan import Plan, RunTask, plan_study
from vkctask.study.summary import SUMMARY_NAME, read_summary
from vkctask.study.sweep import STUDY_NAME, StudyInterrupted, StudyResult, run_study
from vkctask.study.worker import RunRecord, read_record, run_task

__all__ = [
    "DEFAULT_METRICS",
    "STUDY_NAME",
    "SUMMARY_NAME",
    "CliOptions",
    "DaskExecutor",
    "Executor",
    "LoadedStudy",
    "LocalExecutor",
    "Plan",
    "RunRecord",
    "RunTask",
    "Study",
    "StudyInterrupted",
    "StudyResult",
    "is_study_file",
    "load_study",
    "make_executor",
    "plan_study",
    "read_record",
    "read_summary",
    "run_study",
    "run_task",
    "study_from_spec",
]
