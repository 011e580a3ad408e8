"""The tiny synthetic dataset of the report tests (2 objects × 28 meshes: an icosphere and a
box, jittered by level), its measure folder of stand-in metrics, and simulated scores of it.
The ``tiny`` fixture (tests/conftest.py) makes the dataset and the measure folder once per
module."""
import numpy as np
import pandas as pd
import trimesh

from shape_grading.dataset.quality import mesh_quality
from shape_grading.fileio import write_json
from shape_grading.meshio import save_ply

KINDS = ["impulse", "lowerResolution", "outlyingReconNoise", "poissonReconNoise", "smoothness",
         "unproportionalScaling", "whiteNoise"]
OBJECTS = ["ball", "box"]
# the stand-in metrics of tiny_measure and their direction
LOWER = {"truth": True, "noisy": True, "random": False, "saucd": True, "saucd_weighted": True,
         "ssfid": True}


def tiny_dataset(root):
    """2 objects × 28 meshes (icosphere / box, jittered by level) in the build layout."""
    rng = np.random.default_rng(0)
    info = {"format": "shape-grading-dataset/1", "seed": 0, "objects": {}, "meshes": []}
    for obj in OBJECTS:
        ref = trimesh.creation.icosphere(1) if obj == "ball" else \
            trimesh.creation.box().subdivide()
        save_ply(ref, root / "reference" / f"{obj}.ply")
        info["objects"][obj] = {"path": f"reference/{obj}.ply", "quality": mesh_quality(ref)}
        for kind in KINDS:
            for level in range(1, 5):
                mesh = ref.copy()
                mesh.vertices = mesh.vertices + 0.01 * level * rng.standard_normal(
                    mesh.vertices.shape)
                name = f"{obj}_{kind}_{level}"
                save_ply(mesh, root / "distorted" / f"{name}.ply")
                info["meshes"].append({"name": name, "object": obj, "kind": kind,
                                       "level": level, "path": f"distorted/{name}.ply",
                                       "quality": mesh_quality(mesh)})
    write_json(root / "dataset.json", info)
    return root


def tiny_measure(root, rng):
    """A measure folder: 'truth' = level + small noise, 'noisy' = more noise, 'random'."""
    rows = []
    for obj in OBJECTS:
        for kind in KINDS:
            for level in range(1, 5):
                base = [obj, kind, level]
                truth = level + 0.2 * rng.standard_normal()
                rows += [base + ["truth", truth, 0.1, ""],
                         base + ["noisy", level + 2.0 * rng.standard_normal(), 0.1, ""],
                         base + ["random", rng.standard_normal(), 0.1, ""],
                         base + ["saucd", truth + rng.standard_normal(), 0.1, ""],
                         base + ["saucd_weighted", truth + rng.standard_normal(), 0.1, ""],
                         base + ["ssfid", np.nan, 0.0, "unavailable: no weights"]]
    table = pd.DataFrame(rows, columns=["object", "kind", "level", "metric", "value", "seconds",
                                        "error"])
    folder = root / "measure"
    folder.mkdir()
    table.to_csv(folder / "metrics.csv", index=False)
    write_json(folder / "measure.json", {"metrics": {m: {"lower_is_better": v}
                                                     for m, v in LOWER.items()},
                                         "saucd_weights": "all ones"})
    return folder / "metrics.csv"


def simulated_scores(dataset, csv, out, oracle, noise, subjects=6):
    """``human_scores.csv`` of ``subjects`` simulated observers following the metric ``oracle``
    of the measure table ``csv`` (seed 3, no bootstrap), under ``out/human``."""
    from shape_grading.study.scores import scores
    from shape_grading.study.simulate import simulate

    simulate(dataset, out / "sim.sqlite", subjects, oracle=oracle, noise=noise, seed=3,
             measure=csv)
    scores(out / "sim.sqlite", out=out / "human", dataset=dataset, bootstrap=0)
    return out / "human" / "human_scores.csv"
