"""The live view: a web page that shows a run while it is measured, or a finished one.

``mmbvel track --serve`` and ``mmbvel view`` use it. The tracking loop adds
each row to a :class:`LiveState` (references only); a :class:`LiveServer`
beside it serves one self-contained page (its script and style sheet are
this package's data, nothing is fetched from elsewhere) and streams the
rows, the status and the latest frame with its spectrum to every viewer.
This package imports from the layers below it; none of them imports it.
"""

from ._server import DEFAULT_PORT, LiveServer, is_loopback, parse_address
from ._state import RECORD_FIELDS, LiveState, RunDigest, record_from_row

__all__ = ["DEFAULT_PORT", "RECORD_FIELDS", "LiveServer", "LiveState", "RunDigest", "is_loopback",
           "parse_address", "record_from_row"]
