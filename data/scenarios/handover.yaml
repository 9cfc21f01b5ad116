# Scenario 'handover' of the bimanual course package.
# Hand-over: the left arm picks from bin_left and passes the object in mid-air, in the
# handover_zone, to the right arm, which places it in bin_right. Each bin is out of the
# other arm's reach; the zone is within both arms' reach.
# Units: metres and degrees. World frame: z up, floor top at z = 0.
# Each camera body sits at the translation given and looks at the centre of the region it
# covers: bimanual.station.geometry.look_at(p_WC, p_WT) computes such a pose.
name: handover
plant_config:
  # 3 ms: the trials take less CPU than at 2 ms and the spot-checked seeds end as they did;
  # at 4 ms an object dropped into a bin can sink through its 15 mm floor
  # (benchmarks/RESULTS.md, "Trial speed").
  time_step: 0.003
  contact_model: point
  discrete_contact_approximation: lagged
# Each arm lists the cameras its own controller may read (separate-controller designs).
arms:
  left: {iiwa: iiwa_left, wsg: wsg_left, cameras: [camera_bin_left_0, camera_bin_left_1, camera_bin_left_2, camera_handover_0, camera_handover_1, camera_handover_2]}
  right: {iiwa: iiwa_right, wsg: wsg_right, cameras: [camera_bin_right_0, camera_bin_right_1, camera_bin_right_2, camera_handover_0, camera_handover_1, camera_handover_2]}
directives:
- add_model: {name: floor, file: package://bimanual/models/table/floor.sdf}
- add_weld: {parent: world, child: floor::floor}
# The left arm: an iiwa 7 on the floor and a parallel-jaw gripper on its flange.
- add_model:
    name: iiwa_left
    file: package://bimanual/models/iiwa7/iiwa7.sdf
    default_joint_positions: {iiwa_joint_1: [0], iiwa_joint_2: [0.1], iiwa_joint_3: [0], iiwa_joint_4: [-1.2], iiwa_joint_5: [0], iiwa_joint_6: [1.6], iiwa_joint_7: [0]}
- add_weld:
    parent: world
    child: iiwa_left::iiwa_link_0
    X_PC: {translation: [0, 0.5, 0], rotation: !Rpy {deg: [0, 0, 0]}}
- add_model:
    name: wsg_left
    file: package://bimanual/models/wsg50/wsg50.sdf
    default_joint_positions: {left_finger_sliding_joint: [-0.05], right_finger_sliding_joint: [0.05]}
- add_weld:
    parent: iiwa_left::iiwa_link_7
    child: wsg_left::body
    X_PC: {translation: [0, 0, 0.09], rotation: !Rpy {deg: [90, 0, 90]}}
# The right arm: an iiwa 7 on the floor and a parallel-jaw gripper on its flange.
- add_model:
    name: iiwa_right
    file: package://bimanual/models/iiwa7/iiwa7.sdf
    default_joint_positions: {iiwa_joint_1: [0], iiwa_joint_2: [0.1], iiwa_joint_3: [0], iiwa_joint_4: [-1.2], iiwa_joint_5: [0], iiwa_joint_6: [1.6], iiwa_joint_7: [0]}
- add_weld:
    parent: world
    child: iiwa_right::iiwa_link_0
    X_PC: {translation: [0, -0.5, 0], rotation: !Rpy {deg: [0, 0, 0]}}
- add_model:
    name: wsg_right
    file: package://bimanual/models/wsg50/wsg50.sdf
    default_joint_positions: {left_finger_sliding_joint: [-0.05], right_finger_sliding_joint: [0.05]}
- add_weld:
    parent: iiwa_right::iiwa_link_7
    child: wsg_right::body
    X_PC: {translation: [0, 0, 0.09], rotation: !Rpy {deg: [90, 0, 90]}}
# Bins (inside 0.39 x 0.53 x 0.2 m, as Drake's manipulation-station bin).
- add_model: {name: bin_left, file: package://bimanual/models/bin/bin.sdf}
- add_weld:
    parent: world
    child: bin_left::bin_base
    X_PC: {translation: [0.1, 1.05, 0], rotation: !Rpy {deg: [0, 0, 0]}}
- add_model: {name: bin_right, file: package://bimanual/models/bin/bin.sdf}
- add_weld:
    parent: world
    child: bin_right::bin_base
    X_PC: {translation: [0.1, -1.05, 0], rotation: !Rpy {deg: [0, 0, 0]}}
# Objects: primitive stand-ins with the YCB dimensions and masses.
- add_model:
    name: foam_brick
    file: package://bimanual/models/objects/061_foam_brick.sdf
    default_free_body_pose: {base_link: {translation: [0.1, 0.95, 0.03], rotation: !Rpy {deg: [0, 0, 0]}}}
# Camera bodies (visual only); each camera's optical frame is its body frame (+z forward, +y down).
- add_model: {name: camera_bin_left_0, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_left_0::base, X_PC: {translation: [0.204, 1.641, 0.8], rotation: !Rpy {deg: [-141.3, 0, 170]}}}
- add_model: {name: camera_bin_left_1, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_left_1::base, X_PC: {translation: [-0.464, 0.845, 0.8], rotation: !Rpy {deg: [-141.3, 0, -70]}}}
- add_model: {name: camera_bin_left_2, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_left_2::base, X_PC: {translation: [0.56, 0.664, 0.8], rotation: !Rpy {deg: [-141.3, 0, 50]}}}
- add_model: {name: camera_bin_right_0, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_right_0::base, X_PC: {translation: [0.204, -1.641, 0.8], rotation: !Rpy {deg: [-141.3, 0, 10]}}}
- add_model: {name: camera_bin_right_1, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_right_1::base, X_PC: {translation: [-0.464, -0.845, 0.8], rotation: !Rpy {deg: [-141.3, 0, -110]}}}
- add_model: {name: camera_bin_right_2, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_right_2::base, X_PC: {translation: [0.56, -0.664, 0.8], rotation: !Rpy {deg: [-141.3, 0, 130]}}}
- add_model: {name: camera_handover_0, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_handover_0::base, X_PC: {translation: [1.2, 0, 0.8], rotation: !Rpy {deg: [-119.7, 0, 90]}}}
- add_model: {name: camera_handover_1, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_handover_1::base, X_PC: {translation: [0.739, 0.658, 0.8], rotation: !Rpy {deg: [-119.7, 0, 160]}}}
- add_model: {name: camera_handover_2, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_handover_2::base, X_PC: {translation: [0.739, -0.658, 0.8], rotation: !Rpy {deg: [-119.7, 0, 20]}}}
cameras:
# The first camera sets the shared settings (&camera); the others merge them (<<: *camera).
# The bin cameras' full images are 320x240 (45 degrees vertical field of view): a bin look
# renders and fuses in about a third of the CPU time 640x480 takes, and the giver's grasps hold.
# The zone cameras' are 640x480: the receiver's grasp on the held object is chosen from their
# clouds (benchmarks/RESULTS.md, "Trial speed").
# Each camera renders a window of its full image (the full image's focal length and pixel grid,
# the rectangle its regions' boxes project into, 2 pixels more): the clouds cropped to a region
# are the full image's, and the renderer processes a quarter to two thirds of the pixels.
# python -m bimanual.station.camera_window SCENARIO WIDTH HEIGHT prints the windows.
- &camera
  name: camera_bin_left_0
  # columns 87-261, rows 25-213 of 320x240
  width: 175
  height: 189
  focal: !FocalLength {x: 289.7056274847714, y: 289.7056274847714}
  center_x: 72.5
  center_y: 94.5
  X_PB: {base_frame: camera_bin_left_0::base}
  z_near: 0.1
  z_far: 2.5
  clipping_far: 3.0
  rgb: true
  depth: true
  fps: 10.0
  renderer_class: RenderEngineVtk
- <<: *camera
  name: camera_bin_left_1
  # columns 40-264, rows 28-206 of 320x240
  width: 225
  height: 179
  focal: !FocalLength {x: 289.7056274847714, y: 289.7056274847714}
  center_x: 119.5
  center_y: 91.5
  X_PB: {base_frame: camera_bin_left_1::base}
- <<: *camera
  name: camera_bin_left_2
  # columns 42-274, rows 21-222 of 320x240
  width: 233
  height: 202
  focal: !FocalLength {x: 289.7056274847714, y: 289.7056274847714}
  center_x: 117.5
  center_y: 98.5
  X_PB: {base_frame: camera_bin_left_2::base}
- <<: *camera
  name: camera_bin_right_0
  # columns 58-232, rows 25-213 of 320x240
  width: 175
  height: 189
  focal: !FocalLength {x: 289.7056274847714, y: 289.7056274847714}
  center_x: 101.5
  center_y: 94.5
  X_PB: {base_frame: camera_bin_right_0::base}
- <<: *camera
  name: camera_bin_right_1
  # columns 55-279, rows 28-206 of 320x240
  width: 225
  height: 179
  focal: !FocalLength {x: 289.7056274847714, y: 289.7056274847714}
  center_x: 104.5
  center_y: 91.5
  X_PB: {base_frame: camera_bin_right_1::base}
- <<: *camera
  name: camera_bin_right_2
  # columns 45-277, rows 21-222 of 320x240
  width: 233
  height: 202
  focal: !FocalLength {x: 289.7056274847714, y: 289.7056274847714}
  center_x: 114.5
  center_y: 98.5
  X_PB: {base_frame: camera_bin_right_2::base}
- <<: *camera
  name: camera_handover_0
  # columns 100-539, rows 58-436 of 640x480
  width: 440
  height: 379
  focal: !FocalLength {x: 579.4112549695428, y: 579.4112549695428}
  center_x: 219.5
  center_y: 181.5
  X_PB: {base_frame: camera_handover_0::base}
- <<: *camera
  name: camera_handover_1
  # columns 134-568, rows 50-475 of 640x480
  width: 435
  height: 426
  focal: !FocalLength {x: 579.4112549695428, y: 579.4112549695428}
  center_x: 185.5
  center_y: 189.5
  X_PB: {base_frame: camera_handover_1::base}
- <<: *camera
  name: camera_handover_2
  # columns 71-505, rows 50-475 of 640x480
  width: 435
  height: 426
  focal: !FocalLength {x: 579.4112549695428, y: 579.4112549695428}
  center_x: 248.5
  center_y: 189.5
  X_PB: {base_frame: camera_handover_2::base}
# Named boxes for cropping point clouds: bin interiors and work zones, with their cameras.
regions:
  bin_left:
    frame: bin_left::bin_base
    center: [0, 0, 0.11]
    size: [0.39, 0.53, 0.19]
    cameras: [camera_bin_left_0, camera_bin_left_1, camera_bin_left_2]
  bin_right:
    frame: bin_right::bin_base
    center: [0, 0, 0.11]
    size: [0.39, 0.53, 0.19]
    cameras: [camera_bin_right_0, camera_bin_right_1, camera_bin_right_2]
  handover_zone:
    frame: world
    center: [0.5, 0, 0.42]
    size: [0.4, 0.4, 0.36]
    cameras: [camera_handover_0, camera_handover_1, camera_handover_2]
