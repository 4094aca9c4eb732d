"""Files that are either whole or absent: written beside their final name, synced, then renamed over it.

Checkpoints, replay buffers, model files and a study's completion markers all use this, so a crash or a
kill at any moment leaves the previous version (or nothing), never half a file, and a file that exists is
complete. The temporary name carries the process id, so two processes writing one name never share it.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path


def replace_atomically(path: Path, write: Callable[[Path], object]) -> None:
    """``write(tmp)`` writes the content to a temporary sibling of ``path``, which then replaces ``path``."""
    path = Path(path)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_json_atomically(path: Path, data: object) -> None:
    replace_atomically(path, lambda tmp: tmp.write_text(json.dumps(data, indent=2) + "\n"))
