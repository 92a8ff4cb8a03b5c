"""OpenCV (``cv2``), imported without its side effect: its ``__init__`` prepends its own library folder to
``LD_LIBRARY_PATH`` "for sub-processes", which would change the environment of every program a host embedding
rays_vfx starts. The variable is put back as it was."""

import os

_before = os.environ.get("LD_LIBRARY_PATH")
import cv2  # noqa: E402

if _before is None:
    os.environ.pop("LD_LIBRARY_PATH", None)
else:
    os.environ["LD_LIBRARY_PATH"] = _before

__all__ = ["cv2"]
