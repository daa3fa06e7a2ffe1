"""Build the task objects into assets/objects/<object>/: one GLB visual per body and ``object.json``
with each body's collision shapes (boxes and cylinders: compound, convex, cheap for PhysX), its mass,
and the dimensions the env and its success checks use (``meta``).

Frames: every body's origin is at the centre of its bottom face, z up, resting on the table at z = 0.
Run: ``python scripts/assets/build_objects.py`` (``make assets`` does it).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from shapes import Shape, box, box_at, cyl, export_visual, rot_z

OUT = Path(__file__).resolve().parents[2] / "assets" / "objects"

RED, WHITE, NAVY, CREAM, STEEL, GREEN, WOOD = (
    (200, 40, 40, 255),
    (235, 235, 230, 255),
    (30, 40, 80, 255),
    (240, 230, 210, 255),
    (150, 155, 165, 255),
    (40, 150, 70, 255),
    (150, 110, 70, 255),
)


def button() -> dict:
    """Push button: a fixed housing and a cap on a sprung prismatic joint (12 mm travel)."""
    housing = [box([-0.04, -0.04, 0.0], [0.04, 0.04, 0.03], (60, 60, 65, 255))]
    cap = [cyl([0, 0, 0], [0, 0, 0.02], 0.02, RED)]
    meta = dict(
        cap_rest_z=0.025, cap_height=0.02, travel=0.012, pressed_depth=0.006, spring_stiffness=400.0, spring_damping=8.0
    )
    return dict(bodies=dict(housing=dict(shapes=housing, mass=0.5), cap=dict(shapes=cap, mass=0.02)), meta=meta)


def mouse() -> dict:
    """Computer mouse, 110 x 62 x 34 mm; 62 mm across fits the 85 mm gripper stroke."""
    shapes = [
        box([-0.055, -0.031, 0.0], [0.055, 0.031, 0.022], WHITE),
        box([-0.042, -0.025, 0.022], [0.038, 0.025, 0.034], WHITE),
    ]
    return dict(bodies=dict(mouse=dict(shapes=shapes, mass=0.1)), meta=dict(height=0.034))


def mousepad() -> dict:
    half = (0.12, 0.10)
    shapes = [box([-half[0], -half[1], 0.0], [half[0], half[1], 0.004], NAVY)]
    return dict(bodies=dict(mousepad=dict(shapes=shapes, mass=0.2)), meta=dict(half_size=half, thickness=0.004))


def cup() -> dict:
    """Mug: 16-box wall ring on a disk, and a C-shaped handle on +x whose hole (22 x 42 mm) faces y."""
    r_out, wall, height, floor = 0.035, 0.005, 0.09, 0.006
    r_mid = r_out - wall / 2
    n = 16
    seg_half_width = np.pi * r_out / n + 0.001
    shapes: list[Shape] = [cyl([0, 0, 0], [0, 0, floor], r_out, CREAM)]
    for k in range(n):
        a = 360.0 * k / n
        R = rot_z(a)
        shapes.append(box_at(R @ [r_mid, 0, height / 2], [wall / 2, seg_half_width, height / 2], R, CREAM))
    hw = 0.006  # handle half width along y
    x0, x1, t = r_out - 0.002, 0.065, 0.008  # handle from the wall out to x1, bar thickness t
    z0, z1 = 0.020, 0.078
    shapes += [
        box([x0, -hw, z1 - t], [x1, hw, z1], CREAM),  # top bar
        box([x1 - t, -hw, z0], [x1, hw, z1], CREAM),  # outer bar
        box([x0, -hw, z0], [x1, hw, z0 + t], CREAM),
    ]  # bottom bar
    meta = dict(radius=r_out, wall=wall, height=height, handle_hole=dict(x=[r_out, x1 - t], z=[z0 + t, z1 - t]))
    return dict(bodies=dict(cup=dict(shapes=shapes, mass=0.2)), meta=meta)


HOOK_YAWS = (130.0, 180.0, 230.0)  # deg in the holder frame; the robot sits towards yaw 180
HOOK_HEIGHTS = (0.16, 0.21, 0.26)


def holder() -> dict:
    """Mug holder: a weighted plate, a post and three horizontal hooks with upturned tips."""
    post_r, peg_r, peg_len, tip = 0.012, 0.005, 0.09, 0.015
    shapes = [box([-0.07, -0.07, 0.0], [0.07, 0.07, 0.012], WOOD), cyl([0, 0, 0.012], [0, 0, 0.32], post_r, WOOD)]
    hooks = []
    for yaw, h in zip(HOOK_YAWS, HOOK_HEIGHTS):
        d = rot_z(yaw) @ [1.0, 0, 0]
        start, end = np.array([0, 0, h]) + post_r * 0.5 * d, np.array([0, 0, h]) + (post_r + peg_len) * d
        shapes += [cyl(start, end, peg_r, STEEL), cyl(end - [0, 0, peg_r], end + [0, 0, tip], peg_r, STEEL)]
        hooks.append(dict(yaw=yaw, height=h, root=(post_r * d + [0, 0, h]).tolist(), length=peg_len))
    meta = dict(post_radius=post_r, peg_radius=peg_r, tip_height=tip, hooks=hooks)
    return dict(bodies=dict(holder=dict(shapes=shapes, mass=3.0)), meta=meta)


def can() -> dict:
    r, h = 0.033, 0.12
    return dict(
        bodies=dict(can=dict(shapes=[cyl([0, 0, 0], [0, 0, h], r, GREEN)], mass=0.15)), meta=dict(radius=r, height=h)
    )


def rack() -> dict:
    """Carrying rack: a base plate and walls forming 2 x 3 square slots, 3 mm clearance around a can."""
    inner, wall, base, wall_h, cols, rows = 2 * 0.033 + 0.006, 0.006, 0.01, 0.06, 3, 2
    pitch = inner + wall
    sx, sy = cols * pitch + wall, rows * pitch + wall
    shapes = [box([-sx / 2, -sy / 2, 0.0], [sx / 2, sy / 2, base], WOOD)]
    for i in range(cols + 1):
        x = -sx / 2 + i * pitch
        shapes.append(box([x, -sy / 2, base], [x + wall, sy / 2, base + wall_h], WOOD))
    for j in range(rows + 1):
        y = -sy / 2 + j * pitch
        shapes.append(box([-sx / 2, y, base], [sx / 2, y + wall, base + wall_h], WOOD))
    slots = [
        [-sx / 2 + wall + inner / 2 + i * pitch, -sy / 2 + wall + inner / 2 + j * pitch]
        for j in range(rows)
        for i in range(cols)
    ]
    meta = dict(slot_inner=inner, base_height=base, wall_height=wall_h, slots=slots, size=[sx, sy])
    return dict(bodies=dict(rack=dict(shapes=shapes, mass=1.5)), meta=meta)


def _ring(
    radius: float, wall: float, z0: float, z1: float, n: int, color, skip=(), start_deg: float = 0.0
) -> list[Shape]:
    """A cylindrical wall of ``n`` boxes, the first centred at ``start_deg`` (those in ``skip`` left out)."""
    half_width = np.pi * radius / n + 0.001
    out = []
    for k in range(n):
        if k in skip:
            continue
        R = rot_z(start_deg + 360.0 * k / n)
        out.append(box_at(R @ [radius - wall / 2, 0, (z0 + z1) / 2], [wall / 2, half_width, (z1 - z0) / 2], R, color))
    return out


def teapot() -> dict:
    """Teapot: closed body (lid on), a square spout on +y rising at 30 deg from a hole in the wall,
    and a top bar handle along y to grasp from above. Spout tip: ``meta['spout_tip']``."""
    r, wall, h, n = 0.055, 0.005, 0.09, 10
    # wall segment 0 faces +y (90 deg): it is cut open where the spout joins, up to the spout's roof
    shapes = [cyl([0, 0, 0], [0, 0, 0.006], r, BLACK_TEA), cyl([0, 0, h], [0, 0, h + 0.006], r, BLACK_TEA)]
    shapes += _ring(r, wall, 0.0, h, n, BLACK_TEA, skip=(0,), start_deg=90.0)
    R0 = rot_z(90.0)
    seg_half = np.pi * r / n + 0.001
    shapes += [box_at(R0 @ [r - wall / 2, 0, 0.063], [wall / 2, seg_half, 0.027], R0, BLACK_TEA)]
    # Spout: a square channel (inner 26 mm) from the hole at the floor (z 0.006..0.036) outwards along
    # +y, rising 30 deg: upright, the tea rolls back into the pot; tilted well past that, it runs out.
    inner, t, length, pitch = 0.026, 0.004, 0.085, np.deg2rad(30.0)
    d = np.array([0.0, np.cos(pitch), np.sin(pitch)])  # along the spout
    up = np.array([0.0, -np.sin(pitch), np.cos(pitch)])  # across it, in the y-z plane
    R = np.stack([[1.0, 0, 0], d, up], axis=1)  # local x: sideways, y: along, z: across
    base = np.array([0.0, r - 0.004, 0.006 + inner / 2])
    mid = base + d * length / 2
    shapes += [
        box_at(mid - up * (inner / 2 + t / 2), [inner / 2 + t, length / 2, t / 2], R, BLACK_TEA),
        box_at(mid + up * (inner / 2 + t / 2), [inner / 2 + t, length / 2, t / 2], R, BLACK_TEA),
        box_at(mid + R @ [inner / 2 + t / 2, 0, 0], [t / 2, length / 2, inner / 2], R, BLACK_TEA),
        box_at(mid - R @ [inner / 2 + t / 2, 0, 0], [t / 2, length / 2, inner / 2], R, BLACK_TEA),
    ]
    tip = base + d * length
    # Top handle: two posts and a 12 mm bar along y, 4 cm above the lid.
    shapes += [
        box([-0.006, -0.045, h + 0.006], [0.006, -0.035, h + 0.047], WOOD),
        box([-0.006, 0.035, h + 0.006], [0.006, 0.045, h + 0.047], WOOD),
        box([-0.006, -0.045, h + 0.035], [0.006, 0.045, h + 0.047], WOOD),
    ]
    meta = dict(
        radius=r,
        wall=wall,
        height=h,
        handle_z=h + 0.041,
        spout_tip=tip.round(4).tolist(),
        inside=dict(radius=r - wall, z=[0.006, h]),
    )
    return dict(bodies=dict(teapot=dict(shapes=shapes, mass=0.35)), meta=meta)


def tea_cup() -> dict:
    r, wall, h = 0.05, 0.004, 0.07
    shapes = [cyl([0, 0, 0], [0, 0, 0.005], r, WHITE)] + _ring(r, wall, 0.0, h, 20, WHITE)
    return dict(bodies=dict(tea_cup=dict(shapes=shapes, mass=0.25)), meta=dict(radius=r, wall=wall, height=h))


def coaster() -> dict:
    return dict(
        bodies=dict(coaster=dict(shapes=[cyl([0, 0, 0], [0, 0, 0.005], 0.075, WOOD)], mass=0.1)),
        meta=dict(radius=0.075, height=0.005),
    )


BLACK_TEA = (90, 60, 50, 255)

HOUSEHOLD = {
    # name: (shape, size, mass kg, colour); boxes: (length x, width y, height) m; cylinders: (radius, height)
    "soap": ("box", (0.09, 0.055, 0.03), 0.12, (230, 200, 220, 255)),
    "tea_box": ("box", (0.10, 0.06, 0.05), 0.09, (200, 60, 40, 255)),
    "jar": ("cylinder", (0.03, 0.08), 0.18, (200, 170, 60, 255)),
    "spice": ("cylinder", (0.022, 0.10), 0.08, (120, 70, 40, 255)),
    "sponge": ("box", (0.08, 0.06, 0.04), 0.03, (240, 220, 60, 255)),
    "toothpaste": ("box", (0.12, 0.04, 0.04), 0.1, (60, 120, 200, 255)),
    "tin": ("cylinder", (0.028, 0.07), 0.15, (160, 160, 170, 255)),
    "eraser": ("box", (0.11, 0.035, 0.03), 0.06, (90, 160, 90, 255)),
    "block": ("box", (0.05, 0.05, 0.05), 0.08, (180, 120, 200, 255)),
    "roll": ("cylinder", (0.032, 0.06), 0.05, (250, 250, 250, 255)),
}


def household(name: str) -> dict:
    """One of the storage-box objects: a box or an upright cylinder, origin at its bottom centre."""
    kind, size, mass, color = HOUSEHOLD[name]
    if kind == "box":
        lx, wy, h = size
        shapes = [box([-lx / 2, -wy / 2, 0.0], [lx / 2, wy / 2, h], color)]
        width, length, footprint = wy, lx, float(np.hypot(lx, wy) / 2)
    else:
        r, h = size
        shapes = [cyl([0, 0, 0], [0, 0, h], r, color)]
        width, length, footprint = 2 * r, 2 * r, r
    meta = dict(height=h, width=width, length=length, footprint=round(footprint + 0.005, 4))
    return dict(bodies={name: dict(shapes=shapes, mass=mass)}, meta=meta)


def storage_box() -> dict:
    """Open storage box, 50 x 30 cm inside, 8 cm walls: 5 x 2 cells of 10 x 15 cm for the objects."""
    ix, iy, wall, floor, h = 0.50, 0.30, 0.008, 0.008, 0.08
    ox, oy = ix / 2 + wall, iy / 2 + wall
    shapes = [
        box([-ox, -oy, 0.0], [ox, oy, floor], BLUE_BOX),
        box([-ox, -oy, 0.0], [-ix / 2, oy, h], BLUE_BOX),
        box([ix / 2, -oy, 0.0], [ox, oy, h], BLUE_BOX),
        box([-ix / 2, -oy, 0.0], [ix / 2, -iy / 2, h], BLUE_BOX),
        box([-ix / 2, iy / 2, 0.0], [ix / 2, oy, h], BLUE_BOX),
    ]
    cells = [
        [round(-ix / 2 + (i + 0.5) * ix / 5, 4), round(-iy / 2 + (j + 0.5) * iy / 2, 4)]
        for j in range(2)
        for i in range(5)
    ]
    meta = dict(inner=[ix, iy], floor=floor, wall_height=h, cells=cells)
    return dict(bodies=dict(storage_box=dict(shapes=shapes, mass=1.2)), meta=meta)


BLUE_BOX = (70, 120, 180, 255)

OBJECTS = dict(
    button=button,
    mouse=mouse,
    mousepad=mousepad,
    cup=cup,
    holder=holder,
    can=can,
    rack=rack,
    storage_box=storage_box,
    teapot=teapot,
    tea_cup=tea_cup,
    coaster=coaster,
    **{name: (lambda n=name: household(n)) for name in HOUSEHOLD},
)


def write(name: str, obj: dict) -> Path:
    folder = OUT / name
    bodies = {}
    for body, spec in obj["bodies"].items():
        export_visual(spec["shapes"], folder / f"{body}.glb")
        bodies[body] = dict(visual=f"{body}.glb", mass=spec["mass"], shapes=[s.as_dict() for s in spec["shapes"]])
    path = folder / "object.json"
    path.write_text(json.dumps(dict(name=name, bodies=bodies, meta=obj["meta"]), indent=1) + "\n")
    return path


if __name__ == "__main__":
    for name, build in OBJECTS.items():
        print(f"wrote {write(name, build())}")
