"""The report of the paper's comparison: Tables IV-IX and Figs. 8-10 beside the paper's, CSV of
every table, and the paper's qualitative findings checked by name.

Everything here reads the records of ``runs.jsonl`` for the tasks of a
:class:`~gcs_planner.experiment.design.Design`; nothing is recomputed but the aggregates
(:mod:`.statistics`), the SFDRP matrices, the findings (:mod:`.findings`) and the figures
(:mod:`.figures`); :mod:`.writer` writes README.md section by section.
"""

from gcs_planner.experiment.report.findings import EXPLANATIONS, Finding, check_findings
from gcs_planner.experiment.report.statistics import (
    Results,
    Stats,
    holds_finer_check,
    stats_of,
    wilson_interval,
)
from gcs_planner.experiment.report.writer import (
    META_FILE,
    REPORT_FILE,
    read_meta,
    record_invocation,
    write_report,
)

__all__ = ["EXPLANATIONS", "META_FILE", "REPORT_FILE", "Finding", "Results", "Stats",
           "check_findings", "holds_finer_check", "read_meta", "record_invocation", "stats_of",
           "wilson_interval", "write_report"]
