"""Write the example scenes' wall meshes (examples/scenes/meshes/*.usda) from the shapes in
``warp_dem.scenes.equipment``, so the scene files need nothing but files:

    python examples/scenes/make_meshes.py

tests/test_scene_files.py checks that the committed files match what this writes.
"""

import os
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom, Vt

from warp_dem.scenes.equipment import drum_mesh, plate_with_hole

HERE = Path(__file__).resolve().parent / "meshes"


def meshes() -> dict:
    """{file name: (vertices (V,3) m, triangles (T,3))}."""
    h = 0.006  # the silo's orifice: 12 mm square
    return {"drum.usda": drum_mesh(0.05, 0.02),
            "silo_floor.usda": plate_with_hole(0.02, 2 * h),
            "silo_gate.usda": (np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]]),
                               np.array([[0, 1, 2], [0, 2, 3]]))}


def write(path, vertices, triangles) -> None:
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    mesh = UsdGeom.Mesh.Define(stage, "/" + Path(path).stem)
    stage.SetDefaultPrim(mesh.GetPrim())
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(vertices, np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(triangles), 3, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(triangles, np.int32).reshape(-1)))
    stage.GetRootLayer().Export(os.fspath(path))


if __name__ == "__main__":
    HERE.mkdir(exist_ok=True)
    for name, (v, t) in meshes().items():
        write(HERE / name, v, t)
        print(f"wrote {HERE / name}")
