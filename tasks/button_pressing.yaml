# Button pressing (paper V-A, Fig. 4). Poses: world frame (m, deg); waypoints: tcp in the object frame.
name: button_pressing
env_id: ATG-ButtonPressing-v1
horizon: short
max_episode_steps: 200
goal: Press the push button on the table with the closed gripper.
prompt: |
  The robot presses a push button mounted on the table. The button is a square housing with a round
  cap on a spring; the task is done when the cap is pushed down. There is one object-centric
  segment: press(button), relative to the button's frame (origin at the housing's bottom centre,
  z up).
objects:
  button:
    description: square housing (8 x 8 x 3 cm) fixed to the table with a red round cap (4 cm) on a spring
    xy: [-0.15, 0.0]
    xy_half_range: [0.125, 0.15]
    yaw_range: [-180, 180]
    footprint: 0.06
subtasks:
  - {name: press, object: button, kind: press}
expert:
  top:
    - subtask: press
      waypoints:
        - {xyz: [0, 0, 0.14], rpy: [180, 0, 0], gripper: -1}
        - {xyz: [0, 0, 0.075], rpy: [180, 0, 0], gripper: -1, speed: 0.2}
        # Fingertips sit 17 mm below the tcp; the cap top is at 45 mm: push it 10 mm down.
        - {xyz: [0, 0, 0.052], rpy: [180, 0, 0], gripper: -1, speed: 0.05, hold: 5}
source_demos:
  - {variant: top, object_poses: {button: [-0.25, -0.12, 0]}}
  - {variant: top, object_poses: {button: [-0.25, 0.12, 45]}}
  - {variant: top, object_poses: {button: [-0.05, -0.12, 90]}}
  - {variant: top, object_poses: {button: [-0.05, 0.12, -30]}}
