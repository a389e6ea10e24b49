"""asv-node for Python: the ASV loop's payloads (and, to come, its controller runtime).

`asv_node.samples` holds every iceoryx2 payload of the loop as a ctypes structure generated
from the Rust types, so that a Python process maps the same bytes as the Rust ones.
"""

from . import samples

__all__ = ["samples"]
