"""Blender's automatic weights (bone heat) on given bones; run with .venv-blender's python (bpy 5.0.1).

    .venv-blender/bin/python bench/quality/blender_heat.py IN.npz OUT.npz

IN.npz: ``V`` (n, 3) float, ``F`` (m, 3) int, ``heads`` (b, 3), ``tails`` (b, 3), ``parents`` (b,) int
(−1 for a root). The mesh is built directly from the arrays (same vertex order, no merging), an
armature gets one bone per joint (head at the joint, tail a short way off, parented as given but not
connected), and the mesh is parented to it with ARMATURE_AUTO (bone heat), as a Blender user would.

OUT.npz: ``W`` (n, b) float (vertex-group weights as Blender stores them, not renormalised),
``seconds`` (the parent_set operator alone), ``result`` (the operator's return set). Blender prints
its warning ("Bone Heat Weighting: failed to find solution for one or more bones") to this
process's stdout; the caller (baselines.blender_heat) scans it.
"""

import sys
import time

import bpy
import numpy as np


def main(src: str, dst: str) -> None:
    d = np.load(src)
    V, F = d["V"].astype(float), d["F"].astype(int)
    heads, tails, parents = d["heads"].astype(float), d["tails"].astype(float), d["parents"].astype(int)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene

    me = bpy.data.meshes.new("head")
    me.from_pydata(V.tolist(), [], F.tolist())
    me.update()
    ob = bpy.data.objects.new("head", me)
    scene.collection.objects.link(ob)

    arm = bpy.data.armatures.new("rig")
    ao = bpy.data.objects.new("rig", arm)
    scene.collection.objects.link(ao)
    bpy.context.view_layer.objects.active = ao
    ao.select_set(True)
    bpy.ops.object.mode_set(mode="EDIT")
    names = [f"b{j:03d}" for j in range(len(heads))]
    ebs = []
    for j, nm in enumerate(names):
        eb = arm.edit_bones.new(nm)
        eb.head = heads[j].tolist()
        eb.tail = tails[j].tolist()
        ebs.append(eb)
    for j, p in enumerate(parents):
        if p >= 0:
            ebs[j].parent = ebs[p]
            ebs[j].use_connect = False
    bpy.ops.object.mode_set(mode="OBJECT")

    bpy.ops.object.select_all(action="DESELECT")
    ob.select_set(True)
    ao.select_set(True)
    bpy.context.view_layer.objects.active = ao
    t0 = time.perf_counter()
    result = bpy.ops.object.parent_set(type="ARMATURE_AUTO")
    seconds = time.perf_counter() - t0

    W = np.zeros((len(V), len(names)))
    col = {g.index: names.index(g.name) for g in ob.vertex_groups if g.name in names}
    for v in me.vertices:
        for g in v.groups:
            if g.group in col:
                W[v.index, col[g.group]] = g.weight
    np.savez(
        dst,
        W=W,
        seconds=seconds,
        result=str(result),
    )
    print(
        f"blender_heat: {seconds:.2f} s, {int((W.sum(1) > 0).sum())}/{len(V)} vertices weighted", flush=True
    )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
