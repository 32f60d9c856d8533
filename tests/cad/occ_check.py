"""Reads the files pargcn wrote back with Open CASCADE (OCP, from cadquery-ocp-novtk) and checks
them against the JSON answers they came from.

Usage: occ_check.py MANIFEST.json. The manifest lists files with what each must be:
  {"path", "kind": "step"|"iges"|"stl"|"obj", "degree": [du, dv], "poles": [nu, nv],
   "grid": [[u, v], ...], "points": [[x, y, z], ...], "tolerance": t, "triangles": n,
   "cloud": null | {"points": [[x, y, z], ...], "within": T}}
For STEP and IGES: the file holds exactly one face, BRepCheck_Analyzer finds it valid, its
surface is a B-spline of the answer's degrees and pole counts, and at every grid parameter it
equals the answer's surface (`points`, evaluated by pargcn) to `tolerance`; with a `cloud`,
Open CASCADE's distance from every cloud point to the face (BRepExtrema_DistShapeShape, which
finds closest points on the boundary too) is at most `within`. For STL and OBJ:
the file parses and has `triangles` triangles. Prints one line per file; exits 1 on any failure.
"""
import json
import sys

from OCP.BRep import BRep_Tool
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
from OCP.BRepCheck import BRepCheck_Analyzer
from OCP.BRepExtrema import BRepExtrema_DistShapeShape
from OCP.gp import gp_Pnt
from OCP.GeomAbs import GeomAbs_BSplineSurface
from OCP.GeomAdaptor import GeomAdaptor_Surface
from OCP.IFSelect import IFSelect_RetDone
from OCP.IGESControl import IGESControl_Reader
from OCP.RWStl import RWStl
from OCP.STEPControl import STEPControl_Reader
from OCP.TopAbs import TopAbs_FACE
from OCP.TopExp import TopExp_Explorer
from OCP.TopoDS import TopoDS


def read_shape(path, kind):
    reader = STEPControl_Reader() if kind == "step" else IGESControl_Reader()
    status = reader.ReadFile(path)
    if status != IFSelect_RetDone:
        raise AssertionError(f"the {kind} reader refused the file (status {status})")
    reader.TransferRoots()
    return reader.OneShape()


def check_surface(entry):
    shape = read_shape(entry["path"], entry["kind"])
    faces = []
    explorer = TopExp_Explorer(shape, TopAbs_FACE)
    while explorer.More():
        faces.append(TopoDS.Face(explorer.Current()))
        explorer.Next()
    if len(faces) != 1:
        raise AssertionError(f"{len(faces)} faces, expected 1")
    if not BRepCheck_Analyzer(shape).IsValid():
        raise AssertionError("BRepCheck_Analyzer: the shape is not valid")
    adaptor = GeomAdaptor_Surface(BRep_Tool.Surface_s(faces[0]))
    if adaptor.GetType() != GeomAbs_BSplineSurface:
        raise AssertionError(f"surface type {adaptor.GetType()}, expected a B-spline")
    bspline = adaptor.BSpline()
    got = ([bspline.UDegree(), bspline.VDegree()], [bspline.NbUPoles(), bspline.NbVPoles()])
    if got != (entry["degree"], entry["poles"]):
        raise AssertionError(f"degrees and poles {got}, expected {(entry['degree'], entry['poles'])}")
    worst = 0.0
    for (u, v), expected in zip(entry["grid"], entry["points"]):
        p = bspline.Value(u, v)
        d = max(abs(p.X() - expected[0]), abs(p.Y() - expected[1]), abs(p.Z() - expected[2]))
        worst = max(worst, d)
    if worst > entry["tolerance"]:
        raise AssertionError(f"the surface differs by {worst:.3e} > {entry['tolerance']:.3e}")
    summary = f"1 valid face, degrees {got[0]}, poles {got[1]}, largest deviation {worst:.2e}"
    cloud = entry.get("cloud")
    if cloud:
        farthest = 0.0
        for k, (x, y, z) in enumerate(cloud["points"]):
            vertex = BRepBuilderAPI_MakeVertex(gp_Pnt(x, y, z)).Vertex()
            extrema = BRepExtrema_DistShapeShape(vertex, faces[0])
            if not extrema.IsDone():
                raise AssertionError(f"no distance found for point {k}")
            farthest = max(farthest, extrema.Value())
        if farthest > cloud["within"] * (1 + 1e-9):
            raise AssertionError(f"a point lies {farthest:.4e} from the face, beyond {cloud['within']:.4e}")
        summary += f"; every point within {farthest:.3e} <= {cloud['within']:.3e}"
    return summary


def check_mesh(entry):
    if entry["kind"] == "stl":
        triangulation = RWStl.ReadFile_s(entry["path"])
        if triangulation is None:
            raise AssertionError("RWStl could not read the file")
        count = triangulation.NbTriangles()
    else:
        vertices, count = 0, 0
        with open(entry["path"]) as f:
            for line in f:
                words = line.split()
                if not words:
                    continue
                if words[0] == "v":
                    [float(x) for x in words[1:4]]
                    vertices += 1
                elif words[0] == "f":
                    indices = [int(w.split("/")[0]) for w in words[1:]]
                    if len(indices) != 3 or not all(1 <= i <= vertices for i in indices):
                        raise AssertionError(f"bad face line {line.strip()!r}")
                    count += 1
    if count != entry["triangles"]:
        raise AssertionError(f"{count} triangles, expected {entry['triangles']}")
    return f"{count} triangles"


def main():
    manifest = json.load(open(sys.argv[1]))
    failed = 0
    for entry in manifest["files"]:
        try:
            if entry["kind"] in ("step", "iges"):
                result = check_surface(entry)
            else:
                result = check_mesh(entry)
            print(f"ok   {entry['path']}: {result}")
        except Exception as e:  # noqa: BLE001 - every failure is reported, then counted
            failed += 1
            print(f"FAIL {entry['path']}: {e}")
    sys.exit(1 if failed else 0)


main()
