"""The `identify` command line and how a fit is presented (JSON, table, plot).

The top layer: uses every other identify layer's face. The table and the JSON are
identify.analysis's (`table`, `result_dict`: a Fit's report and to_dict), re-exported
here; the figures and tables the subcommands print and draw (`plot_fit`,
`plot_profiles`, `design_table`, `inspect_table`) are callable from Python too.
"""

from ..analysis import common_truth as common_truth
from ..analysis import result_dict as result_dict
from ..analysis import table as table
from ._inspect import inspect_table as inspect_table
from ._main import main as main
from ._report import design_table as design_table
from ._report import load_truthful_campaign as load_truthful_campaign
from ._report import offset_starts as offset_starts
from ._report import plot_fit as plot_fit
from ._report import plot_profiles as plot_profiles

__all__ = [
    "common_truth",
    "design_table",
    "inspect_table",
    "load_truthful_campaign",
    "main",
    "offset_starts",
    "plot_fit",
    "plot_profiles",
    "result_dict",
    "table",
]
