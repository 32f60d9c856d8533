"""Headless check of the FreeCAD plugin (clients/freecad) against a live pargcn server.

Usage: freecad_check.py FREECAD_LIB SERVER_URL CASE.json. Builds a Points object from the case's
points (boundary and true parameters left out), fits it through the plugin, and checks that the
imported feature has one valid face whose surface equals the JSON answer's surface (rebuilt
independently with Part.BSplineSurface from its poles and knots) to 1e-9 of the cloud's extent.
"""
import json
import os
import sys

sys.path.append(sys.argv[1])
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../clients/freecad"))

import FreeCAD  # noqa: E402
import Part  # noqa: E402
import Points  # noqa: E402

import pargcn_freecad  # noqa: E402

server, case = sys.argv[2], sys.argv[3]
cloud = json.load(open(case))["points"]
options = {"fit": {"kind": "bspline", "degree": [3, 3], "levels": 3}, "correction": {"iterations": 5}}

doc = FreeCAD.newDocument("check")
points = doc.addObject("Points::Feature", "Scan")
points.Points = Points.Points([FreeCAD.Vector(*p) for p in cloud])
feature = pargcn_freecad.fit_points(doc, pargcn_freecad.points_of(points), options, server)
shape = feature.Shape
assert len(shape.Faces) == 1, f"{len(shape.Faces)} faces"
assert shape.isValid(), "the imported shape is not valid"
surface = shape.Faces[0].Surface
assert isinstance(surface, Part.BSplineSurface), type(surface)

body, _ = pargcn_freecad.post_cloud("points.xyz", pargcn_freecad.xyz_bytes(pargcn_freecad.points_of(points)), options, server, accept="application/json")
answer = json.loads(body)["surface"]
nu, nv = answer["size"]
du, dv = answer["degree"]


def distinct(knots):
    values, mults = [], []
    for t in knots:
        if values and values[-1] == t:
            mults[-1] += 1
        else:
            values.append(t)
            mults.append(1)
    return values, mults


ku, mu = distinct(answer["knots_u"])
kv, mv = distinct(answer["knots_v"])
poles = [[FreeCAD.Vector(*answer["control_points"][a + b * nu]) for b in range(nv)] for a in range(nu)]
expected = Part.BSplineSurface()
expected.buildFromPolesMultsKnots(poles, mu, mv, ku, kv, False, False, du, dv)
extent = max(max(p[a] for p in cloud) - min(p[a] for p in cloud) for a in range(3))
worst = 0.0
for i in range(11):
    for j in range(11):
        u, v = i / 10, j / 10
        worst = max(worst, (surface.value(u, v) - expected.value(u, v)).Length)
assert worst <= 1e-9 * extent, f"the imported surface differs from the answer by {worst:.3e}"
print(f"ok: one valid face, {surface.NbUPoles}x{surface.NbVPoles} poles, largest deviation {worst:.2e}, "
      f"distance rms {feature.PargcnDistanceRms:.4g}")
