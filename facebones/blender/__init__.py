"""Blender side of facebones: FBX export through Blender, and a Blender add-on.

Blender (``bpy`` 5.0.1, Python 3.11, numpy < 2) lives in its own venv, ``.venv-blender``, made by
``scripts/setup_blender.sh``; nothing here imports ``bpy``: :func:`write_fbx` (a rig to FBX),
:func:`fbx_scene_to_glb` and :func:`glb_scene_to_fbx` (whole characters: armature, skin, shape keys
and takes kept) run that venv's Python in a subprocess. The add-on (``facebones/blender/addon/``, zipped by
``scripts/build_addon.sh``) runs inside Blender and calls facebones the same way, by subprocess.
"""

from .fbx import blender_python, fbx_scene_to_glb, glb_scene_to_fbx, write_fbx

__all__ = ["blender_python", "write_fbx", "fbx_scene_to_glb", "glb_scene_to_fbx"]
