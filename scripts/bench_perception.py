"""Benchmark perception against the simulator's ground truth on randomised scenes, with noise.

For each of ``--scenes`` randomised scenes (``jaxplan.scenarios.random_scene``, seeds
``--first-seed`` on), the head camera takes the default views with the default noise model
(``jaxplan.sensing``), and ``jaxplan.perception.perceive_frames`` builds the scene model from the
frames alone. Against MuJoCo's ground truth: object centre (goal: within 1 cm), yaw modulo the
footprint's symmetry (goal: within 5 deg), table height (goal: within 5 mm), every object found
and no phantom object (detections and true objects matched one to one within 3 cm); also the pick
object chosen by the size rule and by the nearest-to-robot rule, the place pose against the
scene's place target and the top rack's height. Time per frame: the simulated sensing
(ray casting and noise) and the perception, per scene and per view (after one warm-up scene).

Run from the repository root::

    python scripts/bench_perception.py            # 50 scenes, results/bench_perception.json
    python scripts/bench_perception.py --quick    # 5 scenes, results/bench_perception_quick.json
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from jaxplan import perception, sensing
from jaxplan.results import run_metadata, write_json_atomic
from jaxplan.scenarios import random_scene
from jaxplan.scene import default_scene

GOALS = {"centre_m": 0.01, "yaw_deg": 5.0, "table_height_m": 0.005}
MATCH_GATE = 0.03
"""A detection more than this from every true object centre is a phantom [m]."""


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", type=int, default=50)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--quick", action="store_true", help="5 scenes")
    args = parser.parse_args()
    if args.quick:
        args.scenes = 5
    if args.out is None:
        name = "bench_perception_quick.json" if args.quick else "bench_perception.json"
        args.out = Path("results") / name
    return args


def ground_truth(scene) -> dict:
    """Object boxes, table height, rack heights and place target of the simulator."""
    model, data = scene.model, scene.start_data()
    objects = {}
    for name in scene.object_names():
        (g,) = [g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body(name).id]
        objects[name] = (
            data.geom_xpos[g].copy(),
            data.geom_xmat[g].reshape(3, 3).copy(),
            model.geom_size[g].copy(),
        )

    def top(g: int) -> float:
        return float(data.geom_xpos[g][2] + model.geom_size[g][2])

    boards = [g for g in range(model.ngeom) if model.geom(g).name.startswith("shelf_board")]
    return {
        "objects": objects,
        "table_height": top(model.geom("table_top").id),
        "board_tops": [top(g) for g in boards],
        "place": scene.site_pose(scene.place_target),
    }


def yaw_error_deg(rot_detected: np.ndarray, rot: np.ndarray, half: np.ndarray) -> float:
    """Yaw error of the short horizontal axis, modulo 180 deg (90 deg for a square footprint)."""
    symmetry = np.pi / 2 if abs(half[0] - half[1]) < 1e-3 else np.pi
    short = rot[:, int(np.argmin(half[:2]))]
    yaw = np.arctan2(rot_detected[1, 0], rot_detected[0, 0])
    error = (yaw - np.arctan2(short[1], short[0])) % symmetry
    return float(np.rad2deg(min(error, symmetry - error)))


def evaluate(scene, seed: int, views) -> dict:
    truth = ground_truth(scene)
    t0 = time.perf_counter()
    frames = sensing.sense(scene, seed, views=views)
    t1 = time.perf_counter()
    result = perception.perceive_frames(
        frames,
        scene.robot,
        seed=seed,
        pick_rule=perception.matching_scene_object(scene),
        pick_name=scene.pick_object,
    )
    t2 = time.perf_counter()
    names = list(truth["objects"])
    true_centres = np.stack([truth["objects"][n][0] for n in names])
    detected = np.stack([o.center for o in result.objects])
    cost = np.linalg.norm(true_centres[:, None] - detected[None], axis=-1)
    rows, cols = linear_sum_assignment(cost)
    matched = {names[r]: int(c) for r, c in zip(rows, cols, strict=True) if cost[r, c] < MATCH_GATE}
    objects = {}
    for name, (pos, rot, half) in truth["objects"].items():
        if name not in matched:
            objects[name] = {"found": False}
            continue
        obj = result.objects[matched[name]]
        true_half = np.array([*sorted(half[:2]), half[2]])
        objects[name] = {
            "found": True,
            "centre_error_m": float(np.linalg.norm(obj.center - pos)),
            "yaw_error_deg": yaw_error_deg(obj.rot, rot, half),
            "half_extent_error_m": (obj.half - true_half).tolist(),
            "shape": obj.shape,
            "num_points": obj.num_points,
        }
    pick_true = matched.get(scene.pick_object)
    nearest = perception.nearest_to_robot(result.objects, result.robot_xy)
    place_pos, place_rot = truth["place"]
    top_rack = result.top_rack
    return {
        "seed": seed,
        "table_height_error_m": result.table.height - truth["table_height"],
        "objects": objects,
        "num_detected": len(result.objects),
        "num_phantoms": len(result.objects) - len(matched),
        "all_found": len(matched) == len(names),
        "pick_by_size_correct": pick_true is not None and result.pick_index == pick_true,
        "pick_nearest_correct": pick_true is not None and nearest == pick_true,
        "rack_heights_m": [r.height for r in result.racks],
        "top_rack_error_m": None
        if top_rack is None
        else top_rack.height - max(truth["board_tops"]),
        "place_error_m": None
        if result.place_pos is None
        else (result.place_pos - place_pos).tolist(),
        "place_x_axis_error_deg": None
        if result.place_rot is None
        else float(np.rad2deg(np.arccos(np.clip(result.place_rot[:, 0] @ place_rot[:, 0], -1, 1)))),
        "num_points": len(result.cloud),
        "sense_s": t1 - t0,
        "perceive_s": t2 - t1,
    }


def stats(values) -> dict:
    values = np.abs(np.asarray(values, dtype=np.float64))
    return {
        "max": float(values.max()),
        "median": float(np.median(values)),
        "p95": float(np.percentile(values, 95)),
        "count": len(values),
    }


def summarise(rows: list[dict], num_views: int) -> dict:
    found = [o for r in rows for o in r["objects"].values() if o["found"]]
    pick = [r["objects"][r["pick_name"]] for r in rows if r["objects"][r["pick_name"]]["found"]]
    place = [np.linalg.norm(r["place_error_m"]) for r in rows if r["place_error_m"] is not None]
    centre, yaw = (
        stats([o["centre_error_m"] for o in found]),
        stats([o["yaw_error_deg"] for o in found]),
    )
    table = stats([r["table_height_error_m"] for r in rows])
    all_found = sum(r["all_found"] for r in rows)
    phantoms = sum(r["num_phantoms"] for r in rows)
    sense_s, perceive_s = [r["sense_s"] for r in rows], [r["perceive_s"] for r in rows]
    return {
        "num_scenes": len(rows),
        "objects_per_scene": len(rows[0]["objects"]),
        "centre_error_m": centre,
        "pick_object_centre_error_m": stats([o["centre_error_m"] for o in pick]),
        "yaw_error_deg": yaw,
        "table_height_error_m": table,
        "half_extent_error_m": stats([e for o in found for e in o["half_extent_error_m"]]),
        "scenes_with_every_object_found": all_found,
        "phantom_objects": phantoms,
        "pick_by_size_correct": sum(r["pick_by_size_correct"] for r in rows),
        "pick_nearest_correct": sum(r["pick_nearest_correct"] for r in rows),
        "place_position_error_m": stats(place) if place else None,
        "top_rack_height_error_m": stats(
            [r["top_rack_error_m"] for r in rows if r["top_rack_error_m"] is not None]
        ),
        "scenes_with_top_rack": sum(r["top_rack_error_m"] is not None for r in rows),
        "goals_met": {
            "centre_within_1cm": centre["max"] <= GOALS["centre_m"],
            "yaw_within_5deg": yaw["max"] <= GOALS["yaw_deg"],
            "table_height_within_5mm": table["max"] <= GOALS["table_height_m"],
            "every_object_found": all_found == len(rows),
            "no_phantom": phantoms == 0,
        },
        "time": {
            "views_per_scene": num_views,
            "sense_s_per_scene": stats(sense_s),
            "perceive_s_per_scene": stats(perceive_s),
            "sense_s_per_frame_median": float(np.median(sense_s)) / num_views,
            "perceive_s_per_frame_median": float(np.median(perceive_s)) / num_views,
            "total_s_per_scene_median": float(np.median(np.add(sense_s, perceive_s))),
        },
    }


def main() -> None:
    args = parse_args()
    views = sensing.DEFAULT_VIEWS
    perception.perceive(default_scene(), 0, views=views)  # warm-up: compiles the kinematics
    rows = []
    for seed in range(args.first_seed, args.first_seed + args.scenes):
        scene = random_scene(seed)
        row = evaluate(scene, seed, views) | {"pick_name": scene.pick_object}
        rows.append(row)
        worst = max(o.get("centre_error_m", np.inf) for o in row["objects"].values())
        print(
            f"seed {seed:3d}: {row['num_detected']} objects, worst centre {worst * 1e3:.1f} mm, "
            f"table {row['table_height_error_m'] * 1e3:+.2f} mm, "
            f"{row['sense_s'] + row['perceive_s']:.2f} s"
        )
    summary = summarise(rows, len(views))
    camera = sensing.DepthCamera()
    payload = {
        "meta": run_metadata(),
        "settings": {
            "scenes": args.scenes,
            "first_seed": args.first_seed,
            "camera": dataclasses.asdict(camera),
            "views": [dataclasses.asdict(v) for v in views],
            "noise": dataclasses.asdict(sensing.NoiseModel()),
            "perception": dataclasses.asdict(perception.PerceptionConfig()),
            "goals": GOALS,
            "match_gate_m": MATCH_GATE,
        },
        "summary": summary,
        "scenes": rows,
    }
    write_json_atomic(args.out, payload)
    s = summary
    print(
        f"centre error max {s['centre_error_m']['max'] * 1e3:.1f} mm "
        f"(median {s['centre_error_m']['median'] * 1e3:.1f}); yaw max {s['yaw_error_deg']['max']:.1f} deg; "
        f"table max {s['table_height_error_m']['max'] * 1e3:.2f} mm; all found in "
        f"{s['scenes_with_every_object_found']}/{s['num_scenes']}; phantoms {s['phantom_objects']}; "
        f"{s['time']['total_s_per_scene_median']:.2f} s per scene of {len(views)} frames"
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
