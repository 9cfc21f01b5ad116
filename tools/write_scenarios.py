"""Writes data/scenarios/{handover,crossing,shared_bin}.yaml from the layouts at the bottom.

The scenario files are the source of truth and may be edited by hand; this script is how
they were first laid out (arm bases, bins, objects, and cameras aimed with look_at). Run it
with the project venv (`.venv/bin/python tools/write_scenarios.py`) after changing a layout
here, then `make test`. It writes each camera's full image: the files' region cameras render a
window of it, which `python -m bimanual.station.camera_window SCENARIO WIDTH HEIGHT` prints for
copying in (docs/station.md; tests/test_station.py fails on a stale window).
"""

from pathlib import Path

import numpy as np
from pydrake.math import RollPitchYaw

from bimanual.station.geometry import look_at

SCENARIOS = Path(__file__).resolve().parent.parent / "data" / "scenarios"


def look_at_rpy(eye, target):
    """Returns the roll-pitch-yaw (degrees) of a camera at eye looking at target."""
    return np.rad2deg(RollPitchYaw(look_at(eye, target).rotation()).vector())

def num(x, places=3):
    s = f"{x:.{places}f}".rstrip('0').rstrip('.')
    return "0" if s in ("-0", "") else s
def vec(v, places=3): return "[" + ", ".join(num(x, places) for x in v) + "]"
def deg(v): return "[" + ", ".join(num(round(x, 1)) for x in v) + "]"

Q0 = "{iiwa_joint_1: [%s], iiwa_joint_2: [0.1], iiwa_joint_3: [0], iiwa_joint_4: [-1.2], iiwa_joint_5: [0], iiwa_joint_6: [1.6], iiwa_joint_7: [0]}"

ARM_COMMENT = "# The {side} arm: an iiwa 7 on the floor and a parallel-jaw gripper on its flange.\n"

def arm(side, xyz, yaw, q1=0.0, comment=None):
    return (comment or ARM_COMMENT.format(side=side)) + f"""- add_model:
    name: iiwa_{side}
    file: package://bimanual/models/iiwa7/iiwa7.sdf
    default_joint_positions: {Q0 % num(q1)}
- add_weld:
    parent: world
    child: iiwa_{side}::iiwa_link_0
    X_PC: {{translation: {vec(xyz)}, rotation: !Rpy {{deg: [0, 0, {num(yaw)}]}}}}
- add_model:
    name: wsg_{side}
    file: package://bimanual/models/wsg50/wsg50.sdf
    default_joint_positions: {{left_finger_sliding_joint: [-0.05], right_finger_sliding_joint: [0.05]}}
- add_weld:
    parent: iiwa_{side}::iiwa_link_7
    child: wsg_{side}::body
    X_PC: {{translation: [0, 0, 0.09], rotation: !Rpy {{deg: [90, 0, 90]}}}}
"""

def bin_(name, xyz, yaw):
    return f"""- add_model: {{name: {name}, file: package://bimanual/models/bin/bin.sdf}}
- add_weld:
    parent: world
    child: {name}::bin_base
    X_PC: {{translation: {vec(xyz)}, rotation: !Rpy {{deg: [0, 0, {num(yaw)}]}}}}
"""

def obj(name, file_name, body, xyz, rpy=(0, 0, 0)):
    return f"""- add_model:
    name: {name}
    file: package://bimanual/models/objects/{file_name}.sdf
    default_free_body_pose: {{{body}: {{translation: {vec(xyz)}, rotation: !Rpy {{deg: {deg(rpy)}}}}}}}
"""

def cams(prefix, center, radius, height, azimuths, aim_z):
    out = []
    for k, az in enumerate(azimuths):
        a = np.deg2rad(az)
        eye = np.array([center[0] + radius*np.cos(a), center[1] + radius*np.sin(a), height])
        out.append((f"{prefix}_{k}", eye, look_at_rpy(eye, [center[0], center[1], aim_z])))
    return out

def cams_at(prefix, eyes, target):
    """Cameras at the given eyes, all aimed at one target."""
    return [(f"{prefix}_{k}", np.array(eye, dtype=float), look_at_rpy(eye, target)) for k, eye in enumerate(eyes)]

def cam_directives(camlist):
    s = "# Camera bodies (visual only); each camera's optical frame is its body frame (+z forward, +y down).\n"
    for name, eye, rpy in camlist:
        s += f"""- add_model: {{name: {name}, file: package://bimanual/models/camera/camera_box.sdf}}
- add_weld: {{parent: world, child: {name}::base, X_PC: {{translation: {vec(eye)}, rotation: !Rpy {{deg: {deg(rpy)}}}}}}}
"""
    return s

def cam_configs(camlist):
    s = "cameras:\n"
    for i, (name, eye, rpy) in enumerate(camlist):
        if i == 0:
            s += f"""# The first camera sets the shared settings (&camera); the others merge them (<<: *camera).
- &camera
  name: {name}
  X_PB: {{base_frame: {name}::base}}
  width: 640
  height: 480
  focal: !FovDegrees {{y: 45}}
  z_near: 0.1
  z_far: 2.5
  clipping_far: 3.0
  rgb: true
  depth: true
  fps: 10.0
  renderer_class: RenderEngineVtk
"""
        else:
            s += f"""- <<: *camera
  name: {name}
  X_PB: {{base_frame: {name}::base}}
"""
    return s

HEADER = """# Scenario '{name}' of the bimanual course package.
# {desc}
# Units: metres and degrees. World frame: z up, floor top at z = 0.
# Each camera body sits at the translation given and looks at the centre of the region it
# covers: bimanual.station.geometry.look_at(p_WC, p_WT) computes such a pose.
name: {name}
plant_config:
  time_step: 0.002
  contact_model: point
  discrete_contact_approximation: lagged
# Each arm lists the cameras its own controller may read (separate-controller designs).
arms:
  left: {{iiwa: iiwa_left, wsg: wsg_left, cameras: [{left_cameras}]}}
  right: {{iiwa: iiwa_right, wsg: wsg_right, cameras: [{right_cameras}]}}
"""

def region(name, frame, center, size, cams):
    return f"  {name}:\n    frame: {frame}\n    center: {vec(center, 4)}\n    size: {vec(size)}\n    cameras: [{', '.join(c[0] for c in cams)}]\n"

BIN_INNER = [0.39, 0.53, 0.19]   # bin interior (x, y, z) in bin_base, above the floor top
BIN_CENTER = [0, 0, 0.11]

def write(name, desc, arms, bins, objects, camsets, extra_regions=(), arm_cameras=None, bin_regions=()):
    names = {side: ", ".join(c[0] for region in regions for c in camsets[region])
             for side, regions in arm_cameras.items()}
    s = HEADER.format(name=name, desc=desc, left_cameras=names["left"], right_cameras=names["right"])
    s += "directives:\n- add_model: {name: floor, file: package://bimanual/models/table/floor.sdf}\n- add_weld: {parent: world, child: floor::floor}\n"
    s += "".join(arm(*a) for a in arms)
    s += "# Bins (inside 0.39 x 0.53 x 0.2 m, as Drake's manipulation-station bin).\n" + "".join(bin_(*b) for b in bins)
    s += "# Objects: primitive stand-ins with the YCB dimensions and masses.\n" + "".join(obj(*o) for o in objects)
    allc = [c for cs in camsets.values() for c in cs]
    s += cam_directives(allc)
    s += cam_configs(allc)
    s += "# Named boxes for cropping point clouds: bin interiors and work zones, with their cameras.\nregions:\n"
    for b in bins:
        s += region(b[0], f"{b[0]}::bin_base", BIN_CENTER, BIN_INNER, camsets[b[0]])
    for r in extra_regions:
        s += region(r[0], "world", r[1], r[2], camsets[r[0]])
    for name_, bin_name, center, size, comment in bin_regions:  # parts of a bin, in its frame
        s += comment + region(name_, f"{bin_name}::bin_base", center, size, camsets[bin_name])
    (SCENARIOS / f"{name}.yaml").write_text(s)

# handover: bins far apart on the outside, the hand-over zone in front between the arms.
hb = {"bin_left": cams("camera_bin_left", [0.1, 1.05], 0.6, 0.8, [80, 200, 320], 0.05),
      "bin_right": cams("camera_bin_right", [0.1, -1.05], 0.6, 0.8, [-80, -200, -320], 0.05),
      "handover_zone": cams("camera_handover", [0.5, 0], 0.7, 0.8, [0, 70, -70], 0.4)}
write("handover",
      "Hand-over: the left arm picks from bin_left and passes the object in mid-air, in the\n# handover_zone, to the right arm, which places it in bin_right. Each bin is out of the\n# other arm's reach; the zone is within both arms' reach.",
      [("left", [0, 0.5, 0], 0), ("right", [0, -0.5, 0], 0)],
      [("bin_left", [0.1, 1.05, 0], 0), ("bin_right", [0.1, -1.05, 0], 0)],
      [("foam_brick", "061_foam_brick", "base_link", [0.1, 0.95, 0.03])],
      hb, [("handover_zone", [0.5, 0, 0.42], [0.4, 0.4, 0.36])],
      arm_cameras={"left": ["bin_left", "handover_zone"], "right": ["bin_right", "handover_zone"]})

# crossing: the arms face each other across two bins; the plane halfway between the bases
# (x = 0.55) passes through both bin centres and splits each bin between the arms. Each bin's
# cameras: one high between the bins, two on the bin's outer side.
cb = {"bin_left": cams_at("camera_bin_left", [[0.55, -0.03, 1.15], [0.98, 0.8, 0.9], [0.12, 0.8, 0.9]], [0.55, 0.28, 0.11]),
      "bin_right": cams_at("camera_bin_right", [[0.55, 0.03, 1.15], [0.98, -0.8, 0.9], [0.12, -0.8, 0.9]], [0.55, -0.28, 0.11])}
HALF = [0.39, 0.265, 0.19]  # half a bin's interior: its y (world x) split at the bin centre
write("crossing",
      "Crossing: the left arm moves the objects of bin_left into bin_right while the right arm\n"
      "# moves those of bin_right into bin_left, at the same time: the arms pass each other between\n"
      "# the bins. The arms face each other across the bins, the layout the paper's geofence implies\n"
      "# (computed from the bases, it splits both boxes in half): the plane halfway between the bases\n"
      "# (x = 0.55) passes through both bin centres, and each arm works in the halves on its own side\n"
      "# (its objects start there: regions start_left, start_right).",
      [("left", [0, 0, 0], 0, 0.5, "# The left arm: an iiwa 7 on the floor at x = 0, facing +x, and a parallel-jaw gripper on its\n"
                                   "# flange; joint 1 starts turned toward bin_left.\n"),
       ("right", [1.1, 0, 0], 180, 0.5, "# The right arm: the same, at x = 1.1 facing -x, joint 1 turned toward bin_right.\n")],
      [("bin_left", [0.55, 0.28, 0], 90), ("bin_right", [0.55, -0.28, 0], 90)],
      [("foam_brick", "061_foam_brick", "base_link", [0.5, 0.23, 0.03]),
       ("gelatin_box", "009_gelatin_box", "base_link_gelatin", [0.63, 0.34, 0.03]),
       ("potted_meat_can", "010_potted_meat_can", "base_link_meat", [0.5, -0.28, 0.06], (90, 0, 0)),
       ("tomato_soup_can", "005_tomato_soup_can", "base_link_soup", [0.65, -0.23, 0.07], (90, 0, 0))],
      cb, arm_cameras={"left": ["bin_left", "bin_right"], "right": ["bin_left", "bin_right"]},
      bin_regions=[("start_left", "bin_left", [0, 0.1325, 0.11], HALF,
                    "  # Where each bin's objects start: the half of the bin on its owner's side of the plane\n"
                    "  # through the two bin centres (the owner reaches no farther).\n"),
                   ("start_right", "bin_right", [0, -0.1325, 0.11], HALF, "")])

# shared_bin: one source bin in front that both arms reach, a destination bin behind.
sb = {"bin_source": cams("camera_bin_source", [0.55, 0], 0.55, 0.85, [0, 60, -60], 0.05),
      "bin_destination": cams("camera_bin_destination", [-0.55, 0], 0.55, 0.85, [180, 120, -120], 0.05)}
write("shared_bin",
      "Shared bin: both arms clear bin_source (in front, between them) into bin_destination\n# (behind, between them). Each arm works in its own half (y > 0: left, y < 0: right).",
      [("left", [0, 0.45, 0], 0), ("right", [0, -0.45, 0], 0)],
      [("bin_source", [0.55, 0, 0], 0), ("bin_destination", [-0.55, 0, 0], 0)],
      [("foam_brick", "061_foam_brick", "base_link", [0.5, 0.15, 0.05]),
       ("gelatin_box", "009_gelatin_box", "base_link_gelatin", [0.62, -0.14, 0.03]),
       ("sugar_box", "004_sugar_box", "base_link_sugar", [0.62, 0.12, 0.04], (0, 0, 90)),
       ("potted_meat_can", "010_potted_meat_can", "base_link_meat", [0.5, -0.15, 0.06], (90, 0, 0))],
      sb, arm_cameras={"left": ["bin_source", "bin_destination"], "right": ["bin_source", "bin_destination"]})
