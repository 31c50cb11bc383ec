"""OpenAPI examples of the bodies that have no pydantic model (free-form dicts, CSV): one per operation.

Taken from real answers of the app (built-in chart brand-a on a small measured dataset, the
template), shortened; the models' own examples are in schemas.py.
"""

from __future__ import annotations

from bodyatlas.api.schemas import _BODY, _DS

_DIM = {"value": 38.0, "lower": 36.0, "max": 40.0, "below": 2.0, "above": 2.0, "margin": 2.0, "out_by": 0.0}
RECOMMEND = {"chart": "brand-a", "chart_id": "brand-a", "rule": "allowance", "fits": True, "size": "M", "nearest": "M",
             "unit": "in", "dims": {"chest_girth": _DIM,
                                    "waist_girth": dict(_DIM, value=32.0, lower=32.0, max=36.0, below=0.0, above=4.0,
                                                        margin=0.0)},
             "also_fits": []}
EVALUATE = {"chart": "brand-a", "chart_id": "brand-a", "dataset_id": _DS, "rule": "allowance", "unit": "in", "n": 4,
            "fit": 0.75, "outliers": 0.25, "fit_interval": [0.25, 1.0], "fit_with_allowance": 0.75, "fit_strict": 0.0,
            "per_size": {"S": 0, "M": 2, "L": 1}, "per_size_fraction": {"S": 0.0, "M": 0.5, "L": 0.25},
            "outlier_dims": {"chest_girth": {"out_in_nearest": 1, "too_small_in_nearest": 1, "too_big_in_nearest": 0,
                                             "only_dim_out": 0, "outside_every_size": 0, "fit_without": 0.75}},
            "by_gender": {}, "shadowed_sizes": [],
            "bodies": [{"body_id": _BODY, "size": "M", "nearest": "M"}]}
GRADING = {"chart_id": "brand-a", "dataset_id": _DS, "unit": "mm", "n_bodies": 4, "sizes": ["S", "M", "L"],
           "n": {"S": 0, "M": 2, "L": 1},
           "measurements": {"chest_girth": {"mean": [None, 960.0, 1020.0], "sd": [None, 28.3, None],
                                            "grade": [None, None, 60.0]}}}
_JOB = "3e4d5c6b7a8f49e0b1c2d3e4f5a6b7c8"
FIT_MODELS = {"id": _JOB, "state": "SUCCESS", "progress": 1.0, "message": "done", "error": None,
              "chart_id": "brand-b", "dataset_id": _DS, "chart": "brand-b", "unit": "in",
              "dims": ["chest_girth", "waist_girth"], "rule": "allowance", "gender": "male", "n_bodies": 6,
              "n_fitted": 4,
              "sizes": [{"label": "L", "ranges": {"chest_girth": [42, 44], "waist_girth": [36, 38]}, "n": 3,
                         "representative_body_id": _BODY, "medoid_body_id": "8a7b6c5d4e3f41029e8d7c6b5a4f3e2d",
                         "measurements": {"chest_girth": 1098.4, "waist_girth": 941.2, "stature": 1761.0},
                         "medoid_measurements": {"chest_girth": 1101.0, "waist_girth": 950.3, "stature": 1755.2},
                         "members_mean": {"chest_girth": 1103.1, "waist_girth": 947.0, "stature": 1760.8},
                         "inside": {"chest_girth": True, "waist_girth": True},
                         "body_ids": [_BODY],
                         "glb": f"/api/v1/fit-models/{_JOB}/sizes/L/mesh.glb"},
                        {"label": "XS", "ranges": {"chest_girth": [30, 32], "waist_girth": [24, 26]}, "n": 0}]}
GRADING_CSV = (f"Chart,brand-a\nUnit,in\nDataset,{_DS}\nBodies,4\n\nMeasurement,Statistic,Unit,S,M,L\n"
               "People,n,,0,2,1\nChest girth,mean,in,,37.7953,40.1575\nChest girth,sd,in,,1.1142,\n"
               "Chest girth,grade,in,,,2.3622\n")
REPORT = {"requested": {"waist_girth": 50.0}, "original": {"waist_girth": 781.0}, "target": {"waist_girth": 831.0},
          "achieved": {"waist_girth": 829.6}, "change": {"waist_girth": 48.6}, "iterations": 3}  # an enriched body's
TEMPLATE = {"n_vertices": 13718, "n_faces": 27420, "n_bones": 104, "components": [13348, 226, 72, 72]}
LANDMARKS = {"landmarks": {"top_of_head": 881, "cervicale": 858, "suprasternale": 1526}}
HUMANOID = {"skeleton": "anny (MakeHuman default skeleton, 104 bones)",
            "unity": {"Hips": "root", "LeftUpperLeg": "upperleg01.L"},
            "mixamo": {"mixamorig:Hips": "root", "mixamorig:LeftUpLeg": "upperleg01.L"},
            "notes": "Left = the body's own left (+X in the GLB, which faces +Z)."}
CHART_CSV = "# name: tops 2026\n# unit: cm\ndim,S,M\nchest_girth (min),84,92\nchest_girth (max),92,100\n"
MEASUREMENTS_CSV = "id,gender,unit,stature,chest_girth,waist_girth,hip_girth\np01,female,mm,1642,912,781,1004\n"
MJCF = '<mujoco model="body"><worldbody><body name="trunk"><freejoint/>...</body></worldbody></mujoco>'


def json_example(value, **extra) -> dict:
    """The 200 `responses=` entry of a free-form JSON answer, with its example."""
    return {200: {"content": {"application/json": {"example": value}}, **extra}}
SPEC_CSV = ("Chart,brand-a\nUnit,in\nBase size,L\n\nPOM code,POM,Type,Unit,Tol -,Tol +,Ease,S,M,L\n"
            "5.3.4,Chest girth,min,in,2,0,0,34,38,42\n5.3.4,Chest girth,max,in,2,0,0,36,40,44\n"
            "5.3.10,Waist girth,min,in,2,0,0,30,34,38\n5.3.10,Waist girth,max,in,2,0,0,32,36,40\n")  # brand-a's
