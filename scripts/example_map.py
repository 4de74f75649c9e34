#!/usr/bin/env python3
"""Write a TurtleBot3-style example map: a map_server YAML, its PGM and an overlay.

    .venv/bin/python scripts/example_map.py OUT_DIR [--resolution 0.05]

The map is what a SLAM run of a small flat would save: an 8 m x 6 m image at 5 cm a
pixel, unknown (grey) outside the walls, walls two pixels thick, two rooms joined by a
1 m door, a table in the left room and a few specks of unknown inside (sensor noise).
Its origin is not the frame's origin, as a real map's seldom is. The overlay puts the
robot in the left room, the target in the right one and a charging pad (``goal``) by
the door, in map metres. docs/real-drone.md's "Your own map" section, the end-to-end test and
the map rows of the synthesis benchmark use it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml
from PIL import Image

FREE, WALL, UNKNOWN = 254, 0, 205
ORIGIN = (-2.0, -1.5)


def draw(resolution: float = 0.05) -> np.ndarray:
    """The map image (row 0 at the top), ``resolution`` metres a pixel."""

    def px(metres: float) -> int:
        return round(metres / resolution)

    height, width = px(6.0), px(8.0)
    img = np.full((height, width), UNKNOWN, dtype=np.uint8)
    top, left, bottom, right = px(0.5), px(0.5), height - px(0.5), width - px(0.5)
    img[top:bottom, left:right] = FREE
    t = max(1, px(0.1))  # walls 10 cm thick
    img[top : top + t, left:right] = WALL
    img[bottom - t : bottom, left:right] = WALL
    img[top:bottom, left : left + t] = WALL
    img[top:bottom, right - t : right] = WALL
    mid = px(4.0)
    img[top:bottom, mid : mid + t] = WALL  # the wall between the rooms ...
    door = px(3.0)
    img[door : door + px(1.0), mid : mid + t] = FREE  # ... with a 1 m door
    img[px(1.5) : px(2.5), px(1.5) : px(2.5)] = WALL  # a table
    rng = np.random.default_rng(7)
    specks = rng.integers(0, [height, width], size=(12, 2))
    for r, c in specks:
        if img[r, c] == FREE:
            img[r, c] = UNKNOWN
    return img


def overlay() -> dict[str, object]:
    """Robot, target and charging pad in map metres (the frame of the map's origin)."""
    ox, oy = ORIGIN
    return {
        "format": "surveillance-overlay/1",
        "name": "flat",
        "description": "Example map: two rooms and a door; the pad is by the door.",
        "agent": {"start": [ox + 1.25, oy + 1.25], "speed": 1, "may_stay": True},
        "target": {"start": [ox + 6.75, oy + 1.25], "speed": 1, "may_stay": True},
        "sensor": {"range": None},
        "labels": {"goal": [[ox + 3.25, oy + 3.25]]},
        "spec": "G p30 & GF goal",
    }


def write_example(folder: Path, resolution: float = 0.05) -> tuple[Path, Path]:
    """Write ``flat.yaml``, ``flat.pgm`` and ``flat_overlay.yaml``; their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    Image.fromarray(draw(resolution), mode="L").save(folder / "flat.pgm")
    map_yaml = folder / "flat.yaml"
    map_yaml.write_text(
        "image: flat.pgm\n"
        "mode: trinary\n"
        f"resolution: {resolution}\n"
        f"origin: [{ORIGIN[0]}, {ORIGIN[1]}, 0.0]\n"
        "negate: 0\n"
        "occupied_thresh: 0.65\n"
        "free_thresh: 0.196\n"
    )
    over = folder / "flat_overlay.yaml"
    over.write_text(yaml.safe_dump(overlay(), sort_keys=False))
    return map_yaml, over


def main(argv: list[str] | None = None) -> int:
    """Write the example into the folder given."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--resolution", type=float, default=0.05)
    args = parser.parse_args(argv)
    map_yaml, over = write_example(args.out, args.resolution)
    print(f"{map_yaml}\n{over}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
