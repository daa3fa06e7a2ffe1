# Tea pouring (paper V-A, Fig. 4). Poses: world frame (m, deg); waypoints: tcp in the object frame,
# or (segments with `carry`) the carried object's pose in the reference object's frame.
name: tea_pouring
env_id: ATG-TeaPouring-v1
horizon: long
max_episode_steps: 700
goal: Grasp the teapot, pour the tea into the cup, and put the teapot back on the coaster.
prompt: |
  The robot grasps a teapot by its top handle, pours the tea inside it into a cup by tilting it so
  that the tea runs out of the spout, then puts the teapot down on a coaster. There are three
  object-centric segments: grasp(teapot) relative to the teapot's frame, pour(tea_cup) relative to
  the cup's frame, and place(coaster) relative to the coaster's frame. Frames have their origin at
  the object's bottom centre, z up; the teapot's spout points along its +y axis.
objects:
  teapot:
    description: dark teapot, 11 cm diameter, 9 cm tall, top bar handle, spout on +y; holds 25 tea particles
    xy: [-0.28, -0.2]
    xy_half_range: [0.08, 0.08]
    yaw_range: [-30, 30]
    footprint: 0.13
    friction: [0.5, 1.0]
    mass_scale: [0.8, 1.3]
  tea_cup:
    description: white cup, 10 cm diameter, 7 cm tall
    xy: [-0.05, 0.0]
    xy_half_range: [0.05, 0.05]
    footprint: 0.06
  coaster:
    description: round wooden coaster, 15 cm diameter
    xy: [-0.3, 0.22]
    xy_half_range: [0.05, 0.05]
    footprint: 0.09
subtasks:
  - {name: grasp, object: teapot, kind: grasp}
  - {name: pour, object: tea_cup, kind: pour, threshold: 0.6}  # fraction of the tea in the cup
  - {name: place, object: coaster, kind: place}
expert:
  # Grasp the 12 mm handle bar from above, fingers across it: tilting then turns the pot about the
  # fingers' closing axis, which the pads' torsional friction holds. The spout's tip ends 5 mm
  # below the cup's rim, over its centre; pours differ in the side the spout comes from (so the tilt
  # axis), the tilt (75/78/85 deg) and the turning speed (60/45/90 deg/s).
  pour_front:
    - subtask: grasp
      waypoints: &grasp
        - {xyz: [0, 0, 0.25], rpy: [180, 0, 90], gripper: 0.1}
        - {xyz: [0, 0, 0.131], rpy: [180, 0, 90], gripper: 0.1, speed: 0.1}
        - {xyz: [0, 0, 0.131], rpy: [180, 0, 90], gripper: -1, hold: 8}
        - {xyz: [0, 0, 0.30], rpy: [180, 0, 90], gripper: -1, speed: 0.12}
    - subtask: pour
      carry: teapot
      waypoints:
        - {xyz: [-0.0917, 0, 0.1694], rpy: [0, 0, -90], gripper: -1, speed: 0.15}
        - {xyz: [-0.0917, 0, 0.1694], rpy: [-75, 0, -90], gripper: -1, rot_speed: 60, hold: 40}
        - {xyz: [-0.0917, 0, 0.1694], rpy: [0, 0, -90], gripper: -1, rot_speed: 60}
    - subtask: place
      carry: teapot
      waypoints: &place
        - {xyz: [0, 0, 0.10], rpy: [0, 0, 0], gripper: -1}
        - {xyz: [0, 0, 0.012], rpy: [0, 0, 0], gripper: -1, speed: 0.08}
        - {xyz: [0, 0, 0.012], rpy: [0, 0, 0], gripper: 0.1, hold: 10}
        - {xyz: [0, 0, 0.10], rpy: [0, 0, 0], gripper: 0.1, relative: true, speed: 0.15, hold: 10}
  pour_side:
    - {subtask: grasp, waypoints: *grasp}
    - subtask: pour
      carry: teapot
      waypoints:
        - {xyz: [0, 0.0861, 0.1741], rpy: [0, 0, 180], gripper: -1, speed: 0.15}
        - {xyz: [0, 0.0861, 0.1741], rpy: [-78, 0, 180], gripper: -1, rot_speed: 45, hold: 40}
        - {xyz: [0, 0.0861, 0.1741], rpy: [0, 0, 180], gripper: -1, rot_speed: 45}
    - {subtask: place, carry: teapot, waypoints: *place}
  pour_quick:
    - {subtask: grasp, waypoints: *grasp}
    - subtask: pour
      carry: teapot
      waypoints:
        - {xyz: [-0.0721, 0, 0.1838], rpy: [0, 0, -90], gripper: -1, speed: 0.2}
        - {xyz: [-0.0721, 0, 0.1838], rpy: [-85, 0, -90], gripper: -1, rot_speed: 90, hold: 30}
        - {xyz: [-0.0721, 0, 0.1838], rpy: [0, 0, -90], gripper: -1, rot_speed: 90}
    - {subtask: place, carry: teapot, waypoints: *place}
# The paper's tea pouring has three distinct pours, as the default demos do: the paper style
# (`atg demos --style paper`) is the same three demos.
source_demos: &three_pours
  - {variant: pour_front, object_poses: {teapot: [-0.28, -0.2, 0], tea_cup: [-0.05, 0.0, 0], coaster: [-0.3, 0.22, 0]}}
  - {variant: pour_side, object_poses: {teapot: [-0.25, -0.16, 15], tea_cup: [-0.02, -0.03, 0], coaster: [-0.28, 0.2, 0]}}
  - {variant: pour_quick, object_poses: {teapot: [-0.3, -0.24, -15], tea_cup: [-0.07, 0.03, 0], coaster: [-0.32, 0.24, 0]}}
paper_source_demos: *three_pours
