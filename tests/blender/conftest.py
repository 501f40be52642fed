"""The Blender tests run inside the ``bpy`` module (Python 3.13): ``make test-blender``.

Blender's user folders (preferences, extensions) go to a temporary folder for the session, so
installing the extension never touches the user's Blender.
"""

from __future__ import annotations

import os
import tempfile

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="linestyle-bl-user-"))
