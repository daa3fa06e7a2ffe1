# Cup hanging (paper V-A, Fig. 4). Poses: world frame (m, deg); waypoints: tcp in the object frame,
# or (segments with `carry`) the carried object's pose in the reference object's frame.
name: cup_hanging
env_id: ATG-CupHanging-v1
horizon: short
max_episode_steps: 400
goal: Grasp the mug by its rim and hang it by its handle on one of the holder's three hooks.
prompt: |
  The robot picks up a mug standing on the table by its rim and hangs it by the handle on one of the
  three hooks of a mug holder; the handle must be aligned precisely with the narrow hook. There are
  two object-centric segments: grasp(cup), relative to the mug's frame, then hang(holder), relative
  to the holder's frame. Frames have their origin at the object's bottom centre, z up; the mug's
  handle points along its +x axis.
objects:
  cup:
    description: cream mug, 7 cm diameter, 9 cm tall, 200 g, handle on its +x side with a 22 x 42 mm hole
    xy: [-0.2, -0.2]
    xy_half_range: [0.08, 0.08]
    wide_xy_half_range: [0.16, 0.14]
    yaw_range: [-60, 60]
    footprint: 0.07
    friction: [0.5, 1.0]
    mass_scale: [0.7, 1.4]
  holder:
    description: wooden mug holder, 14 cm base, 32 cm post, three steel hooks at 16, 21 and 26 cm
    xy: [0.0, 0.12]
    xy_half_range: [0.04, 0.04]
    wide_xy_half_range: [0.12, 0.1]
    yaw_range: [-15, 15]
    footprint: 0.12
subtasks:
  - {name: grasp, object: cup, kind: grasp}
  - {name: hang, object: holder, kind: hang}
expert:
  # Rim grasp opposite the handle, fingers partly open (gripper -0.15 = 30 mm) around the wall.
  # Hang: the mug's pose in the holder frame puts the handle's hole in front of a hook, threads it
  # with the peg low in the hole, lowers the handle onto the peg, lets go and backs off upwards.
  hook_low:
    - subtask: grasp
      waypoints:
        - {xyz: [-0.0325, 0, 0.18], rpy: [180, 0, 90], gripper: -0.15}
        - {xyz: [-0.0325, 0, 0.078], rpy: [180, 0, 90], gripper: -0.15, speed: 0.1}
        - {xyz: [-0.0325, 0, 0.078], rpy: [180, 0, 90], gripper: -1, hold: 8}
        - {xyz: [-0.0325, 0, 0.20], rpy: [180, 0, 90], gripper: -1, speed: 0.15}
    - subtask: hang
      carry: cup
      waypoints:
        - {xyz: [-0.2600, -0.0500, 0.1600], rpy: [0, 0, 220], gripper: -1}  # around the middle hook's tip
        - {xyz: [-0.0740, 0.1598, 0.1380], rpy: [0, 0, 220], gripper: -1}
        - {xyz: [-0.0548, 0.1368, 0.1180], rpy: [0, 0, 220], gripper: -1, speed: 0.08}
        - {xyz: [-0.0065, 0.0794, 0.1180], rpy: [0, 0, 220], gripper: -1, speed: 0.05}
        - {xyz: [-0.0065, 0.0794, 0.1000], rpy: [0, 0, 220], gripper: -1, speed: 0.03}
        - {xyz: [-0.0065, 0.0794, 0.1000], rpy: [0, 0, 220], gripper: -0.15, hold: 6}
        - {xyz: [0, 0, 0.08], rpy: [0, 0, 0], gripper: -0.15, relative: true, speed: 0.08, hold: 60}
  hook_mid:
    - subtask: grasp
      waypoints:
        - {xyz: [-0.0325, 0, 0.18], rpy: [180, 0, 90], gripper: -0.15}
        - {xyz: [-0.0325, 0, 0.078], rpy: [180, 0, 90], gripper: -0.15, speed: 0.1}
        - {xyz: [-0.0325, 0, 0.078], rpy: [180, 0, 90], gripper: -1, hold: 8}
        - {xyz: [-0.0325, 0, 0.20], rpy: [180, 0, 90], gripper: -1, speed: 0.15}
    - subtask: hang
      carry: cup
      waypoints:
        - {xyz: [-0.1700, -0.0460, 0.1880], rpy: [0, 0, 90], gripper: -1}
        - {xyz: [-0.1400, -0.0460, 0.1680], rpy: [0, 0, 90], gripper: -1, speed: 0.08}
        - {xyz: [-0.0650, -0.0460, 0.1680], rpy: [0, 0, 90], gripper: -1, speed: 0.05}
        - {xyz: [-0.0650, -0.0460, 0.1500], rpy: [0, 0, 90], gripper: -1, speed: 0.03}
        - {xyz: [-0.0650, -0.0460, 0.1500], rpy: [0, 0, 90], gripper: -0.15, hold: 6}
        - {xyz: [0, 0, 0.08], rpy: [0, 0, 0], gripper: -0.15, relative: true, speed: 0.08, hold: 60}
  hook_high:
    - subtask: grasp
      waypoints:
        - {xyz: [-0.0325, 0, 0.18], rpy: [180, 0, 90], gripper: -0.15}
        - {xyz: [-0.0325, 0, 0.078], rpy: [180, 0, 90], gripper: -0.15, speed: 0.1}
        - {xyz: [-0.0325, 0, 0.078], rpy: [180, 0, 90], gripper: -1, hold: 8}
        - {xyz: [-0.0325, 0, 0.20], rpy: [180, 0, 90], gripper: -1, speed: 0.15}
    - subtask: hang
      carry: cup
      waypoints:
        - {xyz: [-0.0740, -0.1598, 0.2380], rpy: [0, 0, 140], gripper: -1}
        - {xyz: [-0.0548, -0.1368, 0.2180], rpy: [0, 0, 140], gripper: -1, speed: 0.08}
        - {xyz: [-0.0065, -0.0794, 0.2180], rpy: [0, 0, 140], gripper: -1, speed: 0.05}
        - {xyz: [-0.0065, -0.0794, 0.2000], rpy: [0, 0, 140], gripper: -1, speed: 0.03}
        - {xyz: [-0.0065, -0.0794, 0.2000], rpy: [0, 0, 140], gripper: -0.15, hold: 6}
        - {xyz: [0, 0, 0.08], rpy: [0, 0, 0], gripper: -0.15, relative: true, speed: 0.08, hold: 60}
# The paper's cup demos are "one for each of the three available hooks" (V-A), as the default ones
# are: the paper style (`atg demos --style paper`) is the same three demos.
source_demos: &one_per_hook
  - {variant: hook_low, object_poses: {cup: [-0.22, -0.2, 30], holder: [0.0, 0.12, 0]}}
  - {variant: hook_mid, object_poses: {cup: [-0.18, -0.22, 0], holder: [0.02, 0.12, 5]}}
  - {variant: hook_high, object_poses: {cup: [-0.2, -0.16, -20], holder: [-0.01, 0.14, -5]}}
paper_source_demos: *one_per_hook
