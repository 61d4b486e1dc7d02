"""The `identify` command line and how a fit is presented (JSON, table, plot).

The top layer: uses every other identify layer's face. The table and the JSON are
identify.analysis's (`table`, `result_dict`: a Fit's report and to_dict), re-exported
here.
"""

from ..analysis import common_truth as common_truth
from ..analysis import result_dict as result_dict
from ..analysis import table as table
from ._main import main as main
from ._report import load_truthful_campaign as load_truthful_campaign
from ._report import offset_starts as offset_starts

__all__ = [
    "common_truth",
    "load_truthful_campaign",
    "main",
    "offset_starts",
    "result_dict",
    "table",
]
