# Scenario 'crossing' of the bimanual course package.
# Crossing: the left arm moves the objects of bin_left into bin_right while the right arm
# moves those of bin_right into bin_left, at the same time: the arms pass each other between
# the bins. The arms face each other across the bins, the layout the paper's geofence implies
# (computed from the bases, it splits both boxes in half): the plane halfway between the bases
# (x = 0.55) passes through both bin centres, and each arm works in the halves on its own side
# (its objects start there: regions start_left, start_right).
# Units: metres and degrees. World frame: z up, floor top at z = 0.
# Each camera body sits at the translation given and looks at the centre of the region it
# covers: bimanual.station.geometry.look_at(p_WC, p_WT) computes such a pose.
name: crossing
plant_config:
  # 3 ms: the trials take less CPU than at 2 ms and the spot-checked seeds end as they did;
  # at 4 ms an object dropped into a bin can sink through its 15 mm floor
  # (benchmarks/RESULTS.md, "Trial speed").
  time_step: 0.003
  contact_model: point
  discrete_contact_approximation: lagged
# Each arm lists the cameras its own controller may read (separate-controller designs).
arms:
  left: {iiwa: iiwa_left, wsg: wsg_left, cameras: [camera_bin_left_0, camera_bin_left_1, camera_bin_left_2, camera_bin_right_0, camera_bin_right_1, camera_bin_right_2]}
  right: {iiwa: iiwa_right, wsg: wsg_right, cameras: [camera_bin_left_0, camera_bin_left_1, camera_bin_left_2, camera_bin_right_0, camera_bin_right_1, camera_bin_right_2]}
directives:
- add_model: {name: floor, file: package://bimanual/models/table/floor.sdf}
- add_weld: {parent: world, child: floor::floor}
# The left arm: an iiwa 7 on the floor at x = 0, facing +x, and a parallel-jaw gripper on its
# flange; joint 1 starts turned toward bin_left.
- add_model:
    name: iiwa_left
    file: package://bimanual/models/iiwa7/iiwa7.sdf
    default_joint_positions: {iiwa_joint_1: [0.5], iiwa_joint_2: [0.1], iiwa_joint_3: [0], iiwa_joint_4: [-1.2], iiwa_joint_5: [0], iiwa_joint_6: [1.6], iiwa_joint_7: [0]}
- add_weld:
    parent: world
    child: iiwa_left::iiwa_link_0
    X_PC: {translation: [0, 0, 0], rotation: !Rpy {deg: [0, 0, 0]}}
- add_model:
    name: wsg_left
    file: package://bimanual/models/wsg50/wsg50.sdf
    default_joint_positions: {left_finger_sliding_joint: [-0.05], right_finger_sliding_joint: [0.05]}
- add_weld:
    parent: iiwa_left::iiwa_link_7
    child: wsg_left::body
    X_PC: {translation: [0, 0, 0.09], rotation: !Rpy {deg: [90, 0, 90]}}
# The right arm: the same, at x = 1.1 facing -x, joint 1 turned toward bin_right.
- add_model:
    name: iiwa_right
    file: package://bimanual/models/iiwa7/iiwa7.sdf
    default_joint_positions: {iiwa_joint_1: [0.5], iiwa_joint_2: [0.1], iiwa_joint_3: [0], iiwa_joint_4: [-1.2], iiwa_joint_5: [0], iiwa_joint_6: [1.6], iiwa_joint_7: [0]}
- add_weld:
    parent: world
    child: iiwa_right::iiwa_link_0
    X_PC: {translation: [1.1, 0, 0], rotation: !Rpy {deg: [0, 0, 180]}}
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
    X_PC: {translation: [0.55, 0.28, 0], rotation: !Rpy {deg: [0, 0, 90]}}
- add_model: {name: bin_right, file: package://bimanual/models/bin/bin.sdf}
- add_weld:
    parent: world
    child: bin_right::bin_base
    X_PC: {translation: [0.55, -0.28, 0], rotation: !Rpy {deg: [0, 0, 90]}}
# Objects: primitive stand-ins with the YCB dimensions and masses.
- add_model:
    name: foam_brick
    file: package://bimanual/models/objects/061_foam_brick.sdf
    default_free_body_pose: {base_link: {translation: [0.5, 0.23, 0.03], rotation: !Rpy {deg: [0, 0, 0]}}}
- add_model:
    name: gelatin_box
    file: package://bimanual/models/objects/009_gelatin_box.sdf
    default_free_body_pose: {base_link_gelatin: {translation: [0.63, 0.34, 0.03], rotation: !Rpy {deg: [0, 0, 0]}}}
- add_model:
    name: potted_meat_can
    file: package://bimanual/models/objects/010_potted_meat_can.sdf
    default_free_body_pose: {base_link_meat: {translation: [0.5, -0.28, 0.06], rotation: !Rpy {deg: [90, 0, 0]}}}
- add_model:
    name: tomato_soup_can
    file: package://bimanual/models/objects/005_tomato_soup_can.sdf
    default_free_body_pose: {base_link_soup: {translation: [0.65, -0.23, 0.07], rotation: !Rpy {deg: [90, 0, 0]}}}
# Camera bodies (visual only); each camera's optical frame is its body frame (+z forward, +y down).
- add_model: {name: camera_bin_left_0, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_left_0::base, X_PC: {translation: [0.55, -0.03, 1.15], rotation: !Rpy {deg: [-163.4, 0, 0]}}}
- add_model: {name: camera_bin_left_1, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_left_1::base, X_PC: {translation: [0.98, 0.8, 0.9], rotation: !Rpy {deg: [-139.5, 0, 140.4]}}}
- add_model: {name: camera_bin_left_2, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_left_2::base, X_PC: {translation: [0.12, 0.8, 0.9], rotation: !Rpy {deg: [-139.5, 0, -140.4]}}}
- add_model: {name: camera_bin_right_0, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_right_0::base, X_PC: {translation: [0.55, 0.03, 1.15], rotation: !Rpy {deg: [-163.4, 0, 180]}}}
- add_model: {name: camera_bin_right_1, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_right_1::base, X_PC: {translation: [0.98, -0.8, 0.9], rotation: !Rpy {deg: [-139.5, 0, 39.6]}}}
- add_model: {name: camera_bin_right_2, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_right_2::base, X_PC: {translation: [0.12, -0.8, 0.9], rotation: !Rpy {deg: [-139.5, 0, -39.6]}}}
cameras:
# The first camera sets the shared settings (&camera); the others merge them (<<: *camera).
# Full images of 320x240 (45 degrees vertical field of view): a look renders and fuses in about a third of the CPU time 640x480 takes, and the
# grasps picked from the coarser clouds hold (benchmarks/RESULTS.md, "Trial speed").
# Each camera renders a window of its full image (the full image's focal length and pixel grid,
# the rectangle its regions' boxes project into, 2 pixels more): the clouds cropped to a region
# are the full image's, and the renderer processes a quarter to two thirds of the pixels.
# python -m bimanual.station.camera_window SCENARIO WIDTH HEIGHT prints the windows.
- &camera
  name: camera_bin_left_0
  # columns 75-244, rows 58-177 of 320x240
  width: 170
  height: 120
  focal: !FocalLength {x: 289.7056274847714, y: 289.7056274847714}
  center_x: 84.5
  center_y: 61.5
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
  # columns 57-259, rows 42-220 of 320x240
  width: 203
  height: 179
  focal: !FocalLength {x: 289.7056274847714, y: 289.7056274847714}
  center_x: 102.5
  center_y: 77.5
  X_PB: {base_frame: camera_bin_left_1::base}
- <<: *camera
  name: camera_bin_left_2
  # columns 60-262, rows 42-220 of 320x240
  width: 203
  height: 179
  focal: !FocalLength {x: 289.7056274847714, y: 289.7056274847714}
  center_x: 99.5
  center_y: 77.5
  X_PB: {base_frame: camera_bin_left_2::base}
- <<: *camera
  name: camera_bin_right_0
  # columns 75-244, rows 58-177 of 320x240
  width: 170
  height: 120
  focal: !FocalLength {x: 289.7056274847714, y: 289.7056274847714}
  center_x: 84.5
  center_y: 61.5
  X_PB: {base_frame: camera_bin_right_0::base}
- <<: *camera
  name: camera_bin_right_1
  # columns 60-262, rows 42-220 of 320x240
  width: 203
  height: 179
  focal: !FocalLength {x: 289.7056274847714, y: 289.7056274847714}
  center_x: 99.5
  center_y: 77.5
  X_PB: {base_frame: camera_bin_right_1::base}
- <<: *camera
  name: camera_bin_right_2
  # columns 57-259, rows 42-220 of 320x240
  width: 203
  height: 179
  focal: !FocalLength {x: 289.7056274847714, y: 289.7056274847714}
  center_x: 102.5
  center_y: 77.5
  X_PB: {base_frame: camera_bin_right_2::base}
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
  # Where each bin's objects start: the half of the bin on its owner's side of the plane
  # through the two bin centres (the owner reaches no farther).
  start_left:
    frame: bin_left::bin_base
    center: [0, 0.1325, 0.11]
    size: [0.39, 0.265, 0.19]
    cameras: [camera_bin_left_0, camera_bin_left_1, camera_bin_left_2]
  start_right:
    frame: bin_right::bin_base
    center: [0, -0.1325, 0.11]
    size: [0.39, 0.265, 0.19]
    cameras: [camera_bin_right_0, camera_bin_right_1, camera_bin_right_2]
