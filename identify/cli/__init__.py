"""The `identify` command line and how a fit is presented (JSON, table, plot).

The top layer: uses every other identify layer's face.
"""

from ._main import main as main
from ._report import common_truth as common_truth
from ._report import load_truthful_campaign as load_truthful_campaign
from ._report import offset_starts as offset_starts
from ._report import result_dict as result_dict
from ._report import table as table

__all__ = [
    "common_truth",
    "load_truthful_campaign",
    "main",
    "offset_starts",
    "result_dict",
    "table",
]
