"""Own objects: export benchmark objects as user MJCF files, and measure the automatic
handle against the generator's.

    python benchmarks/own_objects.py export --out runs/own --limit 2
        writes runs/own/<name>.xml for the first LIMIT objects of train_door and
        train_drawer, runs/own/objects.json (the exported ones and the hand-written test
        objects) and prints one ``hiddenkin open`` command per object
    python benchmarks/own_objects.py handles --limit 50
        exports the first LIMIT objects of every procedural split, loads each back with
        the handle found automatically and named (the generator's handle geom) and prints
        one JSON line: how often the two agree, and the largest handle-centre distance
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

DATA = Path(__file__).parents[1] / "tests" / "data" / "user"
HAND_WRITTEN = [
    (DATA / "cabinet.xml", "door_hinge"),
    (DATA / "cabinet.xml", "drawer_slide"),
    (DATA / "side_drawer.xml", "tray_slide"),
]


def export(out: Path, limit: int) -> list[dict]:
    """Export the first ``limit`` train doors and drawers; returns the objects file's
    entries (exported objects first, then the hand-written ones)."""
    from hiddenkin.assets import load_split
    from hiddenkin.assets.io import to_mjcf

    out.mkdir(parents=True, exist_ok=True)
    entries = []
    for split in ("train_door", "train_drawer"):
        for obj in load_split(split, limit):
            path = to_mjcf(obj, out / f"{obj.name}.xml")
            entries.append({"path": str(path.resolve()), "joint": obj.target_joint})
    entries += [{"path": str(p.resolve()), "joint": j} for p, j in HAND_WRITTEN]
    (out / "objects.json").write_text(json.dumps(entries, indent=1))
    return entries


def handles(limit: int) -> dict:
    """Automatic vs named handle on exported objects of every procedural split."""
    from hiddenkin.assets import load_split
    from hiddenkin.assets.io import to_mjcf
    from hiddenkin.assets.user import load_user_object

    same, total, worst, misses = 0, 0, 0.0, []
    with tempfile.TemporaryDirectory() as tmp:
        for split in ("train_door", "val_door", "train_drawer", "val_drawer"):
            for obj in load_split(split, limit):
                path = to_mjcf(obj, Path(tmp) / f"{obj.name}.xml")
                auto = load_user_object(path, obj.target_joint)
                named = load_user_object(path, obj.target_joint, obj.handle_geom)
                total += 1
                if auto.handle_geom == named.handle_geom:
                    same += 1
                else:
                    misses.append(obj.name)
                worst = max(worst, float(np.linalg.norm(auto.handle.pos - named.handle.pos)))
    return {
        "objects": total,
        "agree": same,
        "agreement": round(same / max(total, 1), 4),
        "max_handle_distance_m": round(worst, 4),
        "disagree": misses,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    e = sub.add_parser("export")
    e.add_argument("--out", default="runs/own")
    e.add_argument("--limit", type=int, default=2)
    h = sub.add_parser("handles")
    h.add_argument("--limit", type=int, default=50)
    args = ap.parse_args(argv)
    if args.what == "export":
        for entry in export(Path(args.out), args.limit):
            print(f"hiddenkin open {entry['path']} --joint {entry['joint']} --seeds 3 --json")
    else:
        print(json.dumps(handles(args.limit)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
