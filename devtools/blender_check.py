"""Import midi-dancer's BVH files into Blender (its Python module, `pip install bpy`, in a venv of its own:
it pins its own Python) as docs/character.md says, and print what Blender makes of them: frame rate,
frames, the character's height and which way it faces.

Run: `python -m venv /tmp/bpyenv && /tmp/bpyenv/bin/pip install bpy`, write the files with
`midi-dancer animate -o air_cm.bvh --fps 30` and `... -o air_m.bvh --fps 30 --units m`, then
`/tmp/bpyenv/bin/python devtools/blender_check.py air_cm.bvh:0.01 air_m.bvh:1`.
"""

import sys

import bpy

for argument in sys.argv[1:]:
    path, scale = argument.rsplit(":", 1)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_anim.bvh(filepath=path, global_scale=float(scale), update_scene_fps=True,
                            update_scene_duration=True, axis_forward="-Z", axis_up="Y")
    scene = bpy.context.scene
    armature = next(o for o in scene.objects if o.type == "ARMATURE")
    bones = armature.data.bones
    height = (max((armature.matrix_world @ b.tail_local).z for b in bones)
              - min((armature.matrix_world @ b.head_local).z for b in bones))
    scene.frame_set(scene.frame_end // 3)
    pose = armature.pose.bones
    wrist_y = (armature.matrix_world @ pose["r_wrist"].head).y - (armature.matrix_world @ pose["HumanoidRoot"].head).y
    left_x = (armature.matrix_world @ pose["l_shoulder"].head).x
    print(f"{path}: {scene.render.fps / scene.render.fps_base:.4f} fps, frames {scene.frame_start}–{scene.frame_end}, "
          f"height {height:.3f} m, wrists {'in front (−Y: faces the front view)' if wrist_y < 0 else 'behind'}, "
          f"left shoulder at {'+X' if left_x > 0 else '−X'}")
