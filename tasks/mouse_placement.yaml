# Mouse placement (paper V-A, Fig. 4). Poses: world frame (m, deg); waypoints: tcp in the object frame,
# or (segments with `carry`) the carried object's pose in the reference object's frame.
name: mouse_placement
env_id: ATG-MousePlacement-v1
horizon: short
max_episode_steps: 300
goal: Grasp the computer mouse and place it onto the mousepad.
prompt: |
  The robot picks up a computer mouse from the table and puts it down on a mousepad. There are two
  object-centric segments: grasp(mouse), relative to the mouse's frame, then place(mousepad),
  relative to the mousepad's frame. Frames have their origin at the object's bottom centre, z up;
  the mouse's x axis runs along its length.
objects:
  mouse:
    description: white computer mouse, 11 x 6.2 x 3.4 cm, 100 g, lying on the table
    xy: [-0.22, -0.15]
    xy_half_range: [0.1, 0.1]
    wide_xy_half_range: [0.16, 0.12]
    yaw_range: [-180, 180]
    footprint: 0.065
    friction: [0.4, 1.0]
    mass_scale: [0.7, 1.5]
  mousepad:
    description: dark blue mousepad, 24 x 20 cm, 4 mm thick
    xy: [-0.15, 0.17]
    xy_half_range: [0.05, 0.04]
    yaw_range: [-20, 20]
    footprint: 0.16
subtasks:
  - {name: grasp, object: mouse, kind: grasp}
  - {name: place, object: mousepad, kind: place}
expert:
  # The two grasps differ by 180 deg about the vertical (paper V-B).
  grasp_a:
    - subtask: grasp
      waypoints:
        - {xyz: [0, 0, 0.12], rpy: [180, 0, 0], gripper: 1}
        - {xyz: [0, 0, 0.024], rpy: [180, 0, 0], gripper: 1, speed: 0.12}
        - {xyz: [0, 0, 0.024], rpy: [180, 0, 0], gripper: -1, hold: 8}
        - {xyz: [0, 0, 0.10], rpy: [180, 0, 0], gripper: -1, speed: 0.15}
    - subtask: place
      carry: mouse
      waypoints:
        - {xyz: [0, 0, 0.09], rpy: [0, 0, 0], gripper: -1}
        - {xyz: [0, 0, 0.012], rpy: [0, 0, 0], gripper: -1, speed: 0.1}
        - {xyz: [0, 0, 0.012], rpy: [0, 0, 0], gripper: 1, hold: 15}
  grasp_b:
    - subtask: grasp
      waypoints:
        - {xyz: [0, 0, 0.12], rpy: [180, 0, 180], gripper: 1}
        - {xyz: [0, 0, 0.024], rpy: [180, 0, 180], gripper: 1, speed: 0.12}
        - {xyz: [0, 0, 0.024], rpy: [180, 0, 180], gripper: -1, hold: 8}
        - {xyz: [0, 0, 0.10], rpy: [180, 0, 180], gripper: -1, speed: 0.15}
    - subtask: place
      carry: mouse
      waypoints:
        - {xyz: [0, 0, 0.09], rpy: [0, 0, 0], gripper: -1}
        - {xyz: [0, 0, 0.012], rpy: [0, 0, 0], gripper: -1, speed: 0.1}
        - {xyz: [0, 0, 0.012], rpy: [0, 0, 0], gripper: 1, hold: 15}
  # The paper-style grasps (`atg demos --style paper`): the same two grasps 180 deg apart about the
  # vertical, but each tilted 35 deg about the mouse's width axis and approached along its own tool
  # axis. A top-down grasp's flip changes the wrist's last joint only, so both grasps have the same
  # manipulability; tilted, the flip moves the other joints too, and one of the two passes near a
  # singularity (docs/generation.md, "When selection matters").
  tilted_a:
    - subtask: grasp
      waypoints:
        - {xyz: [0.0574, 0, 0.1359], rpy: [180, 35, 0], gripper: 1}
        - {xyz: [0.0574, 0, 0.1059], rpy: [180, 35, 0], gripper: 1, speed: 0.12}
        - {xyz: [0, 0, 0.024], rpy: [180, 35, 0], gripper: 1, speed: 0.08}
        - {xyz: [0, 0, 0.024], rpy: [180, 35, 0], gripper: -1, hold: 8}
        - {xyz: [0, 0, 0.10], rpy: [180, 35, 0], gripper: -1, speed: 0.15}
    - subtask: place
      carry: mouse
      waypoints:
        - {xyz: [0, 0, 0.09], rpy: [0, 0, 0], gripper: -1}
        - {xyz: [0, 0, 0.012], rpy: [0, 0, 0], gripper: -1, speed: 0.1}
        - {xyz: [0, 0, 0.012], rpy: [0, 0, 0], gripper: 1, hold: 15}
  tilted_b:
    - subtask: grasp
      waypoints:
        - {xyz: [-0.0574, 0, 0.1359], rpy: [180, 35, 180], gripper: 1}
        - {xyz: [-0.0574, 0, 0.1059], rpy: [180, 35, 180], gripper: 1, speed: 0.12}
        - {xyz: [0, 0, 0.024], rpy: [180, 35, 180], gripper: 1, speed: 0.08}
        - {xyz: [0, 0, 0.024], rpy: [180, 35, 180], gripper: -1, hold: 8}
        - {xyz: [0, 0, 0.10], rpy: [180, 35, 180], gripper: -1, speed: 0.15}
    - subtask: place
      carry: mouse
      waypoints:
        - {xyz: [0, 0, 0.09], rpy: [0, 0, 0], gripper: -1}
        - {xyz: [0, 0, 0.012], rpy: [0, 0, 0], gripper: -1, speed: 0.1}
        - {xyz: [0, 0, 0.012], rpy: [0, 0, 0], gripper: 1, hold: 15}
source_demos:
  - {variant: grasp_a, object_poses: {mouse: [-0.25, -0.18, 20], mousepad: [-0.15, 0.17, 0]}}
  - {variant: grasp_b, object_poses: {mouse: [-0.18, -0.12, -35], mousepad: [-0.12, 0.15, 10]}}
paper_source_demos:
  - {variant: tilted_a, object_poses: {mouse: [-0.25, -0.18, 20], mousepad: [-0.15, 0.17, 0]}}
  - {variant: tilted_b, object_poses: {mouse: [-0.3, -0.06, 0], mousepad: [-0.12, 0.15, 10]}}
