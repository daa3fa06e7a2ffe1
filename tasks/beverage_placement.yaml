# Beverage placement (paper V-A, Fig. 4). Poses: world frame (m, deg); waypoints: tcp in the object
# frame, or (segments with `carry`) the carried object's pose in the reference object's frame.
name: beverage_placement
env_id: ATG-BeveragePlacement-v1
horizon: short
max_episode_steps: 300
goal: Grasp the beverage can and place it upright into a slot of the carrying rack.
prompt: |
  The robot picks up a beverage can standing on the table and places it upright into one of the six
  slots of a carrying rack; the slots are only a few millimetres wider than the can. There are two
  object-centric segments: grasp(can), relative to the can's frame, then place(rack), relative to
  the rack's frame. Frames have their origin at the object's bottom centre, z up.
objects:
  can:
    description: green beverage can, 6.6 cm diameter, 12 cm tall, 150 g, standing upright
    xy: [-0.22, -0.17]
    xy_half_range: [0.1, 0.1]
    yaw_range: [-180, 180]
    footprint: 0.05
    friction: [0.4, 1.0]
    mass_scale: [0.7, 2.0]
  rack:
    description: wooden carrying rack, 24 x 16 cm, 2 x 3 square slots (7.2 cm) with 6 cm walls
    xy: [-0.12, 0.17]
    xy_half_range: [0.05, 0.04]
    yaw_range: [-20, 20]
    footprint: 0.15
subtasks:
  - {name: grasp, object: can, kind: grasp}
  - {name: place, object: rack, kind: place}
expert:
  # Slot centres (rack frame): x in {-0.078, 0, 0.078}, y in {-0.039, 0.039}; floor at z = 0.01.
  slot_front:
    - subtask: grasp
      waypoints:
        - {xyz: [0, 0, 0.20], rpy: [180, 0, 0], gripper: 1}
        - {xyz: [0, 0, 0.105], rpy: [180, 0, 0], gripper: 1, speed: 0.12}
        - {xyz: [0, 0, 0.105], rpy: [180, 0, 0], gripper: -1, hold: 8}
        - {xyz: [0, 0, 0.20], rpy: [180, 0, 0], gripper: -1, speed: 0.15}
    - subtask: place
      carry: can
      waypoints:
        - {xyz: [-0.078, -0.039, 0.11], rpy: [0, 0, 0], gripper: -1}
        - {xyz: [-0.078, -0.039, 0.014], rpy: [0, 0, 0], gripper: -1, speed: 0.06}
        - {xyz: [-0.078, -0.039, 0.014], rpy: [0, 0, 0], gripper: 1, hold: 15}
  slot_back:
    - subtask: grasp
      waypoints:
        - {xyz: [0, 0, 0.20], rpy: [180, 0, 90], gripper: 1}
        - {xyz: [0, 0, 0.105], rpy: [180, 0, 90], gripper: 1, speed: 0.12}
        - {xyz: [0, 0, 0.105], rpy: [180, 0, 90], gripper: -1, hold: 8}
        - {xyz: [0, 0, 0.20], rpy: [180, 0, 90], gripper: -1, speed: 0.15}
    - subtask: place
      carry: can
      waypoints:
        - {xyz: [0.078, 0.039, 0.11], rpy: [0, 0, 0], gripper: -1}
        - {xyz: [0.078, 0.039, 0.014], rpy: [0, 0, 0], gripper: -1, speed: 0.06}
        - {xyz: [0.078, 0.039, 0.014], rpy: [0, 0, 0], gripper: 1, hold: 15}
# The paper demonstrates beverage placement "twice" (V-A), as the default demos do: the paper style
# (`atg demos --style paper`) is the same two demos.
source_demos: &two_demos
  - {variant: slot_front, object_poses: {can: [-0.24, -0.2, 0], rack: [-0.12, 0.17, 0]}}
  - {variant: slot_back, object_poses: {can: [-0.18, -0.14, 0], rack: [-0.1, 0.15, 10]}}
paper_source_demos: *two_demos
