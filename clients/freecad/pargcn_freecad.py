"""pargcn for FreeCAD: fit a B-spline surface to a Points object (or a scan file) with a pargcn
server, and import the answer as a Part feature.

The selected points (or the file) are posted to `POST /v1/parameterize` as multipart/form-data
with the chosen options, asking for `model/step`; the STEP answer is read with `Part.read` into
a `Part::Feature`, and the closest-point distances the server reports (its `pargcn-distance-*`
headers, in the cloud's units) are printed to the report view and stored on the feature.

Everything here uses FreeCAD's Python and the standard library only, so the macro runs in
FreeCAD 0.20 and newer as it is, and headless under `freecadcmd` or `import FreeCAD`.
"""
import json
import os
import tempfile
import urllib.error
import urllib.request
import uuid

import FreeCAD
import Part

DEFAULT_SERVER = os.environ.get("PARGCN_URL", "http://127.0.0.1:8080")
DEFAULT_OPTIONS = {
    "fit": {"kind": "bspline", "degree": [3, 3]},
    "correction": {"iterations": 20},
}


class PargcnError(Exception):
    """The server refused the cloud; the message is its problem detail."""


def _multipart(parts):
    boundary = "pargcn-" + uuid.uuid4().hex
    body = bytearray()
    for name, filename, content_type, data in parts:
        body += f"--{boundary}\r\n".encode()
        disposition = f'form-data; name="{name}"'
        if filename:
            disposition += f'; filename="{filename}"'
        body += f"Content-Disposition: {disposition}\r\nContent-Type: {content_type}\r\n\r\n".encode()
        body += data + b"\r\n"
    body += f"--{boundary}--\r\n".encode()
    return f"multipart/form-data; boundary={boundary}", bytes(body)


def post_cloud(cloud_name, cloud_bytes, options=None, server=DEFAULT_SERVER, accept="model/step", timeout=300):
    """Posts a point file; returns (body, headers) of the answer, or raises PargcnError."""
    options = DEFAULT_OPTIONS if options is None else options
    content_type, body = _multipart(
        [
            ("cloud", cloud_name, "application/octet-stream", cloud_bytes),
            ("options", None, "application/json", json.dumps(options).encode()),
        ]
    )
    request = urllib.request.Request(
        server.rstrip("/") + "/v1/parameterize",
        data=body,
        headers={"Content-Type": content_type, "Accept": accept},
        method="POST",
    )
    try:
        with urllib.request.urlopen(request, timeout=timeout) as reply:
            return reply.read(), {k.lower(): v for k, v in reply.headers.items()}
    except urllib.error.HTTPError as e:
        try:
            detail = json.loads(e.read()).get("detail", "")
        except ValueError:
            detail = ""
        raise PargcnError(f"pargcn answered {e.code}: {detail}") from None


def points_of(obj):
    """The (x, y, z) of a Points object (Points::Feature), in its placement."""
    placement = obj.Placement
    return [tuple(placement.multVec(v)) for v in obj.Points.Points]


def xyz_bytes(points):
    return "".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in points).encode()


def import_step(doc, step, name="PargcnSurface"):
    """A Part feature holding the shape of a STEP answer."""
    handle, path = tempfile.mkstemp(suffix=".step")
    try:
        with os.fdopen(handle, "wb") as f:
            f.write(step)
        shape = Part.read(path)
    finally:
        os.unlink(path)
    feature = doc.addObject("Part::Feature", name)
    feature.Shape = shape
    return feature


def report(feature, headers):
    """Stores the server's distances on the feature and prints them."""
    figures = {k: float(headers[f"pargcn-{k}"]) for k in ("distance-rms", "distance-max", "closest-mse", "radius") if f"pargcn-{k}" in headers}
    for key, value in figures.items():
        prop = "Pargcn" + "".join(w.capitalize() for w in key.split("-"))
        if prop not in feature.PropertiesList:
            feature.addProperty("App::PropertyFloat", prop, "pargcn", f"pargcn {key}")
        setattr(feature, prop, value)
    FreeCAD.Console.PrintMessage(
        "pargcn: distance rms {:.4g}, max {:.4g} (cloud units); closest MSE {:.3g} (unit cube)\n".format(
            figures.get("distance-rms", float("nan")),
            figures.get("distance-max", float("nan")),
            figures.get("closest-mse", float("nan")),
        )
    )
    return figures


def fit_points(doc, points, options=None, server=DEFAULT_SERVER, name="PargcnSurface"):
    """Fits `points` (a list of (x, y, z)); returns the new Part feature."""
    step, headers = post_cloud("points.xyz", xyz_bytes(points), options, server)
    feature = import_step(doc, step, name)
    report(feature, headers)
    doc.recompute()
    return feature


def fit_file(doc, path, options=None, server=DEFAULT_SERVER, name="PargcnSurface"):
    """Fits a scan file (PLY, XYZ, PTS, CSV, OBJ, PCD, LAS, LAZ, E57); returns the Part feature."""
    with open(path, "rb") as f:
        data = f.read()
    step, headers = post_cloud(os.path.basename(path), data, options, server)
    feature = import_step(doc, step, name)
    report(feature, headers)
    doc.recompute()
    return feature
