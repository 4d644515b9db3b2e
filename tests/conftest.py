"""Suite-wide test settings: offscreen GL and a private cache folder per test session."""

import os
import tempfile

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
os.environ.setdefault("ZEROHOI_CACHE", tempfile.mkdtemp(prefix="zerohoi-test-cache-"))
