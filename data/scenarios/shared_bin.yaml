# Scenario 'shared_bin' of the bimanual course package.
# Shared bin: both arms clear bin_source (in front, between them) into bin_destination
# (behind, between them). Each arm works in its own half (y > 0: left, y < 0: right).
# Units: metres and degrees. World frame: z up, floor top at z = 0.
# Each camera body sits at the translation given and looks at the centre of the region it
# covers: bimanual.station.geometry.look_at(p_WC, p_WT) computes such a pose.
name: shared_bin
plant_config:
  # 3 ms: the trials take less CPU than at 2 ms and the spot-checked seeds end as they did;
  # at 4 ms an object dropped into a bin can sink through its 15 mm floor
  # (benchmarks/RESULTS.md, "Trial speed").
  time_step: 0.003
  contact_model: point
  discrete_contact_approximation: lagged
# Each arm lists the cameras its own controller may read (separate-controller designs).
arms:
  left: {iiwa: iiwa_left, wsg: wsg_left, cameras: [camera_bin_source_0, camera_bin_source_1, camera_bin_source_2, camera_bin_destination_0, camera_bin_destination_1, camera_bin_destination_2]}
  right: {iiwa: iiwa_right, wsg: wsg_right, cameras: [camera_bin_source_0, camera_bin_source_1, camera_bin_source_2, camera_bin_destination_0, camera_bin_destination_1, camera_bin_destination_2]}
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
    X_PC: {translation: [0, 0.45, 0], rotation: !Rpy {deg: [0, 0, 0]}}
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
    X_PC: {translation: [0, -0.45, 0], rotation: !Rpy {deg: [0, 0, 0]}}
- add_model:
    name: wsg_right
    file: package://bimanual/models/wsg50/wsg50.sdf
    default_joint_positions: {left_finger_sliding_joint: [-0.05], right_finger_sliding_joint: [0.05]}
- add_weld:
    parent: iiwa_right::iiwa_link_7
    child: wsg_right::body
    X_PC: {translation: [0, 0, 0.09], rotation: !Rpy {deg: [90, 0, 90]}}
# Bins (inside 0.39 x 0.53 x 0.2 m, as Drake's manipulation-station bin).
- add_model: {name: bin_source, file: package://bimanual/models/bin/bin.sdf}
- add_weld:
    parent: world
    child: bin_source::bin_base
    X_PC: {translation: [0.55, 0, 0], rotation: !Rpy {deg: [0, 0, 0]}}
- add_model: {name: bin_destination, file: package://bimanual/models/bin/bin.sdf}
- add_weld:
    parent: world
    child: bin_destination::bin_base
    X_PC: {translation: [-0.55, 0, 0], rotation: !Rpy {deg: [0, 0, 0]}}
# Objects: primitive stand-ins with the YCB dimensions and masses.
- add_model:
    name: foam_brick
    file: package://bimanual/models/objects/061_foam_brick.sdf
    default_free_body_pose: {base_link: {translation: [0.5, 0.15, 0.05], rotation: !Rpy {deg: [0, 0, 0]}}}
- add_model:
    name: gelatin_box
    file: package://bimanual/models/objects/009_gelatin_box.sdf
    default_free_body_pose: {base_link_gelatin: {translation: [0.62, -0.14, 0.03], rotation: !Rpy {deg: [0, 0, 0]}}}
- add_model:
    name: sugar_box
    file: package://bimanual/models/objects/004_sugar_box.sdf
    default_free_body_pose: {base_link_sugar: {translation: [0.62, 0.12, 0.04], rotation: !Rpy {deg: [0, 0, 90]}}}
- add_model:
    name: potted_meat_can
    file: package://bimanual/models/objects/010_potted_meat_can.sdf
    default_free_body_pose: {base_link_meat: {translation: [0.5, -0.15, 0.06], rotation: !Rpy {deg: [90, 0, 0]}}}
# Camera bodies (visual only); each camera's optical frame is its body frame (+z forward, +y down).
- add_model: {name: camera_bin_source_0, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_source_0::base, X_PC: {translation: [1.1, 0, 0.85], rotation: !Rpy {deg: [-145.5, 0, 90]}}}
- add_model: {name: camera_bin_source_1, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_source_1::base, X_PC: {translation: [0.825, 0.476, 0.85], rotation: !Rpy {deg: [-145.5, 0, 150]}}}
- add_model: {name: camera_bin_source_2, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_source_2::base, X_PC: {translation: [0.825, -0.476, 0.85], rotation: !Rpy {deg: [-145.5, 0, 30]}}}
- add_model: {name: camera_bin_destination_0, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_destination_0::base, X_PC: {translation: [-1.1, 0, 0.85], rotation: !Rpy {deg: [-145.5, 0, -90]}}}
- add_model: {name: camera_bin_destination_1, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_destination_1::base, X_PC: {translation: [-0.825, 0.476, 0.85], rotation: !Rpy {deg: [-145.5, 0, -150]}}}
- add_model: {name: camera_bin_destination_2, file: package://bimanual/models/camera/camera_box.sdf}
- add_weld: {parent: world, child: camera_bin_destination_2::base, X_PC: {translation: [-0.825, -0.476, 0.85], rotation: !Rpy {deg: [-145.5, 0, -30]}}}
cameras:
# The first camera sets the shared settings (&camera); the others merge them (<<: *camera).
# Full images of 640x480 (45 degrees vertical field of view).
# Each camera renders a window of its full image (the full image's focal length and pixel grid,
# the rectangle its regions' boxes project into, 2 pixels more): the clouds cropped to a region
# are the full image's, and the renderer processes a quarter to two thirds of the pixels.
# python -m bimanual.station.camera_window SCENARIO WIDTH HEIGHT prints the windows.
- &camera
  name: camera_bin_source_0
  # columns 107-532, rows 86-360 of 640x480
  width: 426
  height: 275
  focal: !FocalLength {x: 579.4112549695428, y: 579.4112549695428}
  center_x: 212.5
  center_y: 153.5
  X_PB: {base_frame: camera_bin_source_0::base}
  z_near: 0.1
  z_far: 2.5
  clipping_far: 3.0
  rgb: true
  depth: true
  fps: 10.0
  renderer_class: RenderEngineVtk
- <<: *camera
  name: camera_bin_source_1
  # columns 127-549, rows 36-448 of 640x480
  width: 423
  height: 413
  focal: !FocalLength {x: 579.4112549695428, y: 579.4112549695428}
  center_x: 192.5
  center_y: 203.5
  X_PB: {base_frame: camera_bin_source_1::base}
- <<: *camera
  name: camera_bin_source_2
  # columns 90-512, rows 36-448 of 640x480
  width: 423
  height: 413
  focal: !FocalLength {x: 579.4112549695428, y: 579.4112549695428}
  center_x: 229.5
  center_y: 203.5
  X_PB: {base_frame: camera_bin_source_2::base}
- <<: *camera
  name: camera_bin_destination_0
  # columns 107-532, rows 86-360 of 640x480
  width: 426
  height: 275
  focal: !FocalLength {x: 579.4112549695428, y: 579.4112549695428}
  center_x: 212.5
  center_y: 153.5
  X_PB: {base_frame: camera_bin_destination_0::base}
- <<: *camera
  name: camera_bin_destination_1
  # columns 90-512, rows 36-448 of 640x480
  width: 423
  height: 413
  focal: !FocalLength {x: 579.4112549695428, y: 579.4112549695428}
  center_x: 229.5
  center_y: 203.5
  X_PB: {base_frame: camera_bin_destination_1::base}
- <<: *camera
  name: camera_bin_destination_2
  # columns 127-549, rows 36-448 of 640x480
  width: 423
  height: 413
  focal: !FocalLength {x: 579.4112549695428, y: 579.4112549695428}
  center_x: 192.5
  center_y: 203.5
  X_PB: {base_frame: camera_bin_destination_2::base}
# Named boxes for cropping point clouds: bin interiors and work zones, with their cameras.
regions:
  bin_source:
    frame: bin_source::bin_base
    center: [0, 0, 0.11]
    size: [0.39, 0.53, 0.19]
    cameras: [camera_bin_source_0, camera_bin_source_1, camera_bin_source_2]
  bin_destination:
    frame: bin_destination::bin_base
    center: [0, 0, 0.11]
    size: [0.39, 0.53, 0.19]
    cameras: [camera_bin_destination_0, camera_bin_destination_1, camera_bin_destination_2]
