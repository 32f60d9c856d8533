openapi: 3.1.0
info:
  title: pargcn
  version: 1.0.0
  summary: Meshless parameterization of scattered point clouds and tensor-product surface fitting.
  description: |
    POST a point cloud (JSON, protobuf, or a scan file: PLY, XYZ/PTS/CSV, OBJ, PCD, LAS/LAZ, E57 as
    multipart/form-data), with or without boundary parameters; get back a planar
    parameterization (one (u, v) per point, in input order), the least-squares surface fitted at
    those parameters (control points in the caller's coordinates) and its error. Errors (`mse`,
    `max_error`, `closest_*`) are measured in the unit-cube frame (subtract the per-axis minimum,
    divide by the largest extent), so they compare across clouds.

    Bodies are JSON, or protobuf (`application/protobuf`; schema `proto/pargcn/v1/pargcn.proto`)
    for large clouds. Every error is `application/problem+json` (RFC 9457) with a stable `type`
    `urn:pargcn:problem:<kind>`; the kinds are listed under the Problem schema.

    Limits (server flags): request body at most `--max-body-bytes` (default 64 MiB), at most
    `--max-points` points (default 1,000,000): beyond either, 413; a request whose estimated
    peak memory exceeds `--max-memory` (default half the machine's) also gets 413
    (`memory-limit`), before its work starts. At most `--workers`
    parameterizations run at once and `--queue` (default 32) wait; beyond that, 503 with
    `Retry-After` at once. A request not answered within `--timeout` seconds (default 60,
    queueing included) gets 504, and its work is cancelled (as is the work of a client that
    disconnects). On shutdown, queued requests get 503 `shutting-down` at once, running ones
    finish within `--drain-seconds` or are cancelled with the same 503. Responses are
    gzip-compressed when the request says `Accept-Encoding: gzip`; a request body may be sent
    with `Content-Encoding: gzip` (the body limit applies to the inflated size; other
    encodings get 415). Every response carries `x-request-id` (the caller's, if sent).

    A point file's header count is believed only as far as the bytes behind it: a count above
    what `--max-points` and `--max-memory` allow is 413 `too-many-points` before anything is
    read, and a count that disagrees with the data is 422 `point-file` naming both numbers.
    Light requests (not pargcn, under 2,048 points, a Bézier fit of degree at most 3 or none,
    at most the default corrections) have workers and a queue of their own, so they do not wait
    behind heavy fits. `--max-work` (off by default) refuses a request whose estimated work
    (seconds of one core) exceeds it with 413 `work-limit`. An answer counts in the memory
    budget until its last byte is written; a client that reads nothing of it for
    `--write-timeout` seconds (default 30) is dropped, and one address may hold at most
    `--max-connections-per-client` connections (default 64; beyond, 503
    `too-many-connections` and the connection closed). A multipart form's `cloud` and
    `options` parts may each come once (a repeat is 400 `malformed-body` naming it). A server
    run with `--refuse-laz` answers a LAZ `cloud` with 415 `unsupported-media-type`.

    With `--api-keys FILE`, `/v1/parameterize` and `/v1/models` require `Authorization: Bearer
    <key>` (401 `unauthorized` without one of the file's keys; 429 `too-many-requests` when a
    key has `--max-connections-per-client` requests in flight); the probes, the viewer, the
    examples and `/openapi.yaml` stay open, and `/metrics` too unless `--metrics-addr` moves it.

    Requests are strict: an unknown key is a 400 `unknown-key` naming the key and the known
    key closest to it (`did you mean correction?`); `source` and `description` (the case files'
    metadata) are accepted and ignored. The boundary points must be listed in their order
    along the boundary (either way round): their uv, joined in that order, must form a simple
    closed polygon, else 422 `boundary-not-simple`. Without `boundary` (or with indices but no
    uv), the boundary is found: its outer loop, four corners, chord-length uv (the response's
    `boundary`, `detected: true`); a closed, folded or multi-piece cloud is 422 `not-a-disk` or
    `several-pieces`. Without `radius`, r = 0.2·√(264/m). Every number of an answer is finite; an
    input whose answer would overflow gets 422 `non-finite-output` instead. Values echoed in
    an error's `detail` are cut to about 1 KiB.
servers:
  - url: http://127.0.0.1:8080
paths:
  /v1/parameterize:
    post:
      operationId: parameterize
      summary: Parameterize a cloud and fit a surface.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/ParameterizeRequest'
          application/protobuf:
            schema:
              type: string
              format: binary
              description: A pargcn.v1.ParameterizeRequest message.
          multipart/form-data:
            schema:
              type: object
              required: [cloud]
              properties:
                cloud:
                  type: string
                  format: binary
                  description: |
                    A point file; its format from the part's file name (.ply, .xyz, .pts, .txt,
                    .csv, .obj, .pcd, .las, .laz, .e57) or content type. A `.json` part is a
                    whole request. A malformed file is a 422 `point-file` naming the line or
                    byte offset; an unknown format a 400 `unknown-format`.
                options:
                  type: string
                  description: A JSON object of the request's fields other than `points`.
            encoding:
              options:
                contentType: application/json
      parameters:
        - name: resolution
          in: query
          required: false
          description: The mesh grid of OBJ and STL answers (resolution² cells, two triangles each).
          schema:
            type: integer
            minimum: 1
            maximum: 1024
            default: 64
      responses:
        '200':
          description: The parameters, the fitted surface and its errors.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ParameterizeResponse'
            application/protobuf:
              schema:
                type: string
                format: binary
                description: A pargcn.v1.ParameterizeResponse message.
            model/step:
              schema:
                type: string
                description: ISO 10303-21 (AP214), one ADVANCED_FACE on the B_SPLINE_SURFACE_WITH_KNOTS.
            model/iges:
              schema:
                type: string
                description: IGES 5.3, one entity 128.
            model/obj:
              schema:
                type: string
                description: A triangulation of the surface with the parameters as vt.
            model/stl:
              schema:
                type: string
                format: binary
                description: A binary STL triangulation of the surface.
            text/csv:
              schema:
                type: string
                description: index,x,y,z,u,v per point, after a comment line naming pargcn.
        '400':
          $ref: '#/components/responses/Problem'
        '401':
          $ref: '#/components/responses/Problem'
        '406':
          $ref: '#/components/responses/Problem'
        '408':
          $ref: '#/components/responses/Problem'
        '413':
          $ref: '#/components/responses/Problem'
        '415':
          $ref: '#/components/responses/Problem'
        '422':
          $ref: '#/components/responses/Problem'
        '429':
          $ref: '#/components/responses/Problem'
        '500':
          $ref: '#/components/responses/Problem'
        '503':
          $ref: '#/components/responses/Problem'
        '504':
          $ref: '#/components/responses/Problem'
  /v1/models:
    get:
      operationId: listModels
      summary: The loaded models, the default, and checkpoints that failed to load.
      responses:
        '200':
          description: The registry.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ModelList'
        '401':
          $ref: '#/components/responses/Problem'
        '429':
          $ref: '#/components/responses/Problem'
  /v1/models/{name}:
    get:
      operationId: getModel
      summary: Every loaded version of one model (`name`, or `name@version` for one), with its full metadata (model.json).
      parameters:
        - name: name
          in: path
          required: true
          schema:
            type: string
      responses:
        '200':
          description: The versions.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ModelDetail'
        '400':
          $ref: '#/components/responses/Problem'
        '401':
          $ref: '#/components/responses/Problem'
        '404':
          $ref: '#/components/responses/Problem'
        '429':
          $ref: '#/components/responses/Problem'
  /healthz:
    get:
      operationId: healthz
      summary: Liveness; 200 whenever the process answers.
      responses:
        '200':
          description: Alive.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
  /readyz:
    get:
      operationId: readyz
      summary: Readiness; 200 with at least one model loaded and not shutting down, else 503.
      responses:
        '200':
          description: Ready.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Ready'
        '503':
          $ref: '#/components/responses/Problem'
  /metrics:
    get:
      operationId: metrics
      summary: Prometheus metrics (text exposition format 0.0.4).
      responses:
        '200':
          description: The metrics.
          content:
            text/plain:
              schema:
                type: string
  /:
    get:
      operationId: viewer
      summary: The web viewer (HTML); it fits the first example at once, `/?example=NAME` another, `/?example=` none.
      description: |
        A single page, embedded in the binary with its script, style and the vendored three.js
        (served under `/viewer/`); it loads nothing from another origin. It sends its clouds to
        `POST /v1/parameterize` like any client.
      parameters:
        - name: example
          in: query
          required: false
          schema:
            type: string
      responses:
        '200':
          description: The page.
          content:
            text/html:
              schema:
                type: string
  /v1/examples:
    get:
      operationId: listExamples
      summary: The embedded example clouds.
      responses:
        '200':
          description: The examples.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ExampleList'
  /v1/examples/{name}:
    get:
      operationId: getExample
      summary: A ready request for one example, to send to POST /v1/parameterize unchanged.
      description: The case file (points, its true boundary, `true_uv`, `source`, `description`)
        with parameter correction of 20 iterations.
      parameters:
        - name: name
          in: path
          required: true
          schema:
            type: string
      responses:
        '200':
          description: The request.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ParameterizeRequest'
        '400':
          $ref: '#/components/responses/Problem'
        '404':
          $ref: '#/components/responses/Problem'
  /openapi.yaml:
    get:
      operationId: openapi
      summary: This document.
      responses:
        '200':
          description: The OpenAPI document (YAML).
          content:
            application/yaml:
              schema: {}
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
      description: |
        One of the keys of the server's `--api-keys` file, required by /v1/parameterize and
        /v1/models when the server has one (the operations' 401); a server without the flag is
        open, so the operations declare no requirement.
  responses:
    Problem:
      description: An RFC 9457 problem.
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
  schemas:
    Point3:
      type: array
      items:
        type: number
      minItems: 3
      maxItems: 3
    Point2:
      type: array
      items:
        type: number
      minItems: 2
      maxItems: 2
    Degree:
      type: array
      items:
        type: integer
        minimum: 1
        maximum: 10
      minItems: 2
      maxItems: 2
    Fit:
      oneOf:
        - type: object
          required: [kind]
          additionalProperties: false
          properties:
            kind:
              const: bezier
            degree:
              $ref: '#/components/schemas/Degree'
            outliers:
              type: number
              minimum: 0
              exclusiveMaximum: 0.5
              description: Fit robustly, ignoring at most this share of the points (stray
                points of a scan); the ones ignored are in the response's `outliers` and are
                left out of every error figure and of the tolerance.
        - type: object
          required: [kind]
          additionalProperties: false
          properties:
            kind:
              const: bspline
            degree:
              $ref: '#/components/schemas/Degree'
            levels:
              type: integer
              minimum: 0
              maximum: 6
              description: Levels of uniform refinement L (2^L intervals per direction), default 4.
            smoothing:
              type: number
              minimum: 0
              description: Weight of the thin-plate energy, default 1e-6.
            tolerance:
              type: number
              exclusiveMinimum: 0
              description: Fit to a tolerance - the largest closest-point distance allowed, in
                the points' units. The knots are refined (non-uniform, per direction) from one
                interval per direction until every point is within it or `max_poles` is
                reached; each fit is corrected (the request's `correction`, or the default
                one). Not with `levels`.
            max_poles:
              type: integer
              minimum: 1
              maximum: 2500
              description: With `tolerance` - the most control points, default 2500 (at least
                (d1 + 1)(d2 + 1)).
            outliers:
              type: number
              minimum: 0
              exclusiveMaximum: 0.5
              description: Fit robustly, ignoring at most this share of the points (stray
                points of a scan); the ones ignored are in the response's `outliers` and are
                left out of every error figure and of the tolerance.
    ParameterizeRequest:
      type: object
      required: [points]
      additionalProperties: false
      properties:
        source:
          type: string
          description: Metadata (where the cloud came from); ignored.
        description:
          type: string
          description: Metadata; ignored.
        points:
          type: array
          items:
            $ref: '#/components/schemas/Point3'
          minItems: 1
          description: The cloud, caller's coordinates.
        boundary:
          type: object
          additionalProperties: false
          description: |
            Absent, or without indices and uv: detected. `indices` without `uv`: those points
            ordered into a loop and parameterized as a detected boundary is. With `uv`: used as
            given.
          properties:
            indices:
              type: array
              items:
                type: integer
                minimum: 0
              description: |
                Indices into points of the boundary points (at least 3 with uv, 4 without), in
                their order along the boundary when uv are given: their uv, joined in this
                order, must form a simple closed polygon.
            uv:
              type: array
              items:
                $ref: '#/components/schemas/Point2'
              description: Their parameters in [0, 1]², one per index.
            corners:
              type: array
              items:
                type: integer
                minimum: 0
              minItems: 4
              maxItems: 4
              description: |
                Without uv: the corner points at uv (0,0), (1,0), (1,1), (0,1), which must lie on
                the boundary loop in its order (either way round); absent, the sharpest turns.
        method:
          type: string
          enum: [pargcn, lpsp, recd, uniform]
          default: pargcn
        model:
          type: string
          description: '`name` or `name@version` (default: the promoted default model - the server''s --default-model, else the DEFAULT file of its model directory, else the embedded pargcn-d2@1; the highest version of a name when no version is given).'
        radius:
          type: number
          exclusiveMinimum: 0
          description: Radius of the neighbourhood graph, unit-cube frame; absent, 0.2·√(264/m).
        postprocess:
          type: boolean
          default: true
        fit:
          description: The surface to fit; absent means a bicubic Bézier patch, null means none.
          oneOf:
            - $ref: '#/components/schemas/Fit'
            - type: 'null'
        correction:
          type: object
          additionalProperties: false
          description: Parameter correction (alternate closest-point projection and refitting).
          properties:
            iterations:
              type: integer
              minimum: 0
              maximum: 1000
              default: 20
            tolerance:
              type: number
              minimum: 0
              default: 1.0e-4
            boundary:
              type: string
              enum: [fixed, slide]
              description: Default fixed for a given boundary, slide for one whose uv are ours.
        true_uv:
          type: array
          items:
            $ref: '#/components/schemas/Point2'
          description: The true parameters of every point, when known; the response reports the error.
        report:
          type: object
          additionalProperties: false
          description: Extras of the response that grow with the cloud (deviation maps, what the
            viewer draws), each off unless true.
          properties:
            distances:
              type: boolean
              description: Every point's signed closest-point distance (positive along Su × Sv).
            radius_graph:
              type: boolean
              description: The radius graph's edges.
            surface_grid:
              type: boolean
              description: The fitted surface sampled on a grid of its parameters.
            points:
              type: boolean
              description: The cloud as read (for a point file).
    Surface:
      type: object
      required: [kind, degree, knots_u, knots_v, control_points, size]
      properties:
        kind:
          type: string
          enum: [bezier, bspline]
        degree:
          $ref: '#/components/schemas/Degree'
        knots_u:
          type: array
          items:
            type: number
        knots_v:
          type: array
          items:
            type: number
        control_points:
          type: array
          items:
            $ref: '#/components/schemas/Point3'
          description: size[0] × size[1] control points, row-major, u fastest, caller's coordinates.
        size:
          type: array
          items:
            type: integer
          minItems: 2
          maxItems: 2
    Face:
      type: object
      required: [surface, mse, max_error, closest_mse, closest_max_error]
      description: One fitted face - its surface and its own error figures (unit-cube frame,
        as the top-level ones).
      properties:
        surface:
          $ref: '#/components/schemas/Surface'
        points:
          type: array
          items:
            type: integer
            minimum: 0
          description: The indices of the points the face covers, increasing; absent when it
            covers them all.
        mse:
          type: [number, 'null']
        max_error:
          type: [number, 'null']
        closest_mse:
          type: [number, 'null']
        closest_max_error:
          type: [number, 'null']
    ParameterizeResponse:
      type: object
      required: [params, surface, mse, max_error, closest_mse, closest_max_error, method, model, radius, postprocess, fit, diagnostics, timings_ms, faces]
      properties:
        params:
          type: array
          items:
            $ref: '#/components/schemas/Point2'
          description: One (u, v) per input point, input order.
        surface:
          oneOf:
            - $ref: '#/components/schemas/Surface'
            - type: 'null'
        mse:
          type: [number, 'null']
          description: (1/3m) Σ ‖S(u_k) − p_k‖² at the returned parameters, unit-cube frame.
        max_error:
          type: [number, 'null']
        closest_mse:
          type: [number, 'null']
          description: The same at each point's closest point on the surface.
        closest_max_error:
          type: [number, 'null']
        distance:
          type: object
          required: [rms, max, p95]
          description: Closest-point distances between the points and the surface, caller's units.
          properties:
            rms:
              type: number
            max:
              type: number
            p95:
              type: number
            within_tolerance:
              type: number
              minimum: 0
              maximum: 1
              description: For a tolerance fit - the share of points within the tolerance.
        distances:
          type: array
          items:
            type: number
          description: With `report.distances` - every point's signed closest-point distance to
            the surface (positive along Su × Sv), caller's units, input order.
        radius_graph:
          type: array
          items:
            type: array
            items:
              type: integer
              minimum: 0
            minItems: 2
            maxItems: 2
          description: With `report.radius_graph` - the radius graph's edges, each once, as
            index pairs (interior point first; both interior - the smaller index first).
        points:
          type: array
          items:
            $ref: '#/components/schemas/Point3'
          description: With `report.points` - the cloud as the server read it (from a point
            file, say), caller's coordinates, input order.
        faces:
          type: array
          items:
            $ref: '#/components/schemas/Face'
          description: The answer's faces - one for a one-patch answer, equal to `surface` and
            the top-level errors; none without a fit.
        outliers:
          type: object
          required: [share, indices]
          description: With `fit.outliers` - the points the robust fit ignored (at most the
            share asked for), left out of `mse`, `max_error`, `closest_*`, `distance`, the
            correction history and the tolerance; `params` (their projections onto the surface)
            and `distances` still have them.
          properties:
            share:
              type: number
            indices:
              type: array
              items:
                type: integer
                minimum: 0
        surface_grid:
          type: object
          required: [resolution, points]
          description: With `report.surface_grid` and a fit - the surface at the
            (resolution + 1)² parameters (i/r, j/r), u fastest, caller's coordinates.
          properties:
            resolution:
              type: integer
            points:
              type: array
              items:
                $ref: '#/components/schemas/Point3'
        boundary:
          type: object
          required: [indices, uv, detected, holes]
          description: The boundary the run used.
          properties:
            indices:
              type: array
              items:
                type: integer
            uv:
              type: array
              items:
                $ref: '#/components/schemas/Point2'
            corners:
              type: array
              items:
                type: integer
              minItems: 4
              maxItems: 4
            detected:
              type: boolean
              description: Whether the uv are ours (detected, or the caller's points ordered).
            holes:
              type: integer
              description: Inner holes of a detected boundary (their points stay interior).
        correction:
          type: object
          required: [iterations, closest_mse]
          properties:
            iterations:
              type: integer
            closest_mse:
              type: array
              items:
                type: number
        method:
          type: string
          enum: [pargcn, lpsp, recd, uniform]
        model:
          oneOf:
            - type: object
              required: [name, version]
              properties:
                name:
                  type: string
                version:
                  type: string
            - type: 'null'
        radius:
          type: number
        postprocess:
          type: boolean
        fit:
          oneOf:
            - type: object
              required: [kind, degree]
              properties:
                kind:
                  type: string
                  enum: [bezier, bspline]
                degree:
                  $ref: '#/components/schemas/Degree'
                levels:
                  type: integer
                smoothing:
                  type: number
                tolerance:
                  type: number
                  description: For a tolerance fit - the tolerance as run, points' units.
                max_poles:
                  type: integer
                tolerance_met:
                  type: boolean
                  description: For a tolerance fit - whether every point is within the
                    tolerance (false when `max_poles` stopped the refinement).
                refinements:
                  type: integer
                  description: For a tolerance fit - the knot insertions made.
                poles:
                  type: integer
                  description: For a tolerance fit - the control points used.
                outliers:
                  type: number
                  description: The share of points a robust fit could ignore, as asked.
            - type: 'null'
        param_error:
          type: object
          required: [rms, max]
          properties:
            rms:
              type: number
            max:
              type: number
        diagnostics:
          type: object
          required: [interior, boundary, edges, fallbacks, postprocess_fallbacks]
          properties:
            interior:
              type: integer
            boundary:
              type: integer
            edges:
              type: integer
            fallbacks:
              type: integer
              description: LPSP rows whose projected ring was open (see docs/api.md).
            postprocess_fallbacks:
              type: integer
            holes:
              type: integer
        timings_ms:
          type: object
          required: [boundary, graph, weights, solve, postprocess, fit, correction, total]
          properties:
            boundary:
              type: number
              description: The cloud validated and its boundary given or found.
            graph:
              type: number
            weights:
              type: number
            solve:
              type: number
            postprocess:
              type: number
            fit:
              type: number
            correction:
              type: number
            total:
              type: number
    Problem:
      type: object
      required: [type, title, status, detail]
      properties:
        type:
          type: string
          description: |
            urn:pargcn:problem:<kind>. Kinds: malformed-body, unknown-key, unknown-format and
            malformed-request (400, the last for a request that is not valid HTTP/1.1),
            unauthorized (401), not-acceptable (406), body-timeout (408), body-too-large,
            too-many-points, memory-limit and work-limit (413), uri-too-long (414),
            too-many-requests (429), headers-too-large (431),
            unsupported-media-type (415, also for an unsupported Content-Encoding); 422:
            empty-cloud, non-finite-coordinate, duplicate-points, too-few-boundary-points,
            boundary-length-mismatch, boundary-index-out-of-range, boundary-index-repeated,
            uv-out-of-range, boundary-not-simple, extent-overflow, cut-off-points,
            invalid-option, underdetermined-fit, singular-fit, solve-failed, unknown-model,
            non-finite-output, not-a-disk, several-pieces, boundary-corner, point-file; 404: not-found, unknown-model; 405: method-not-allowed;
            500: internal; 503: overloaded, not-ready, method-unavailable, shutting-down,
            too-many-connections;
            504: timeout.
        title:
          type: string
        status:
          type: integer
        detail:
          type: string
          description: What is wrong and what to do about it.
        field:
          type: string
          description: Where in the request, e.g. points[17][1] or boundary.indices[5].
        instance:
          type: string
        retry_after:
          type: integer
          description: Seconds to wait (503 overloaded; also the Retry-After header).
    ModelSummary:
      type: object
      required: [name, version, degree, radius, prior, parameter_count, created, sha256, source, default]
      properties:
        name:
          type: string
        version:
          type: string
        degree:
          type: integer
        radius:
          type: number
        prior:
          type: string
          enum: [none, lpsp]
        parameter_count:
          type: integer
        created:
          type: string
        sha256:
          type: string
        source:
          type: string
          description: The checkpoint directory, or "embedded".
        default:
          type: boolean
    ModelList:
      type: object
      required: [default, models, broken]
      properties:
        default:
          type: [string, 'null']
        models:
          type: array
          items:
            $ref: '#/components/schemas/ModelSummary'
        broken:
          type: array
          items:
            type: object
            required: [path, error]
            properties:
              path:
                type: string
              error:
                type: string
    ModelDetail:
      type: object
      required: [name, versions]
      properties:
        name:
          type: string
        versions:
          type: array
          items:
            type: object
            required: [name, version, degree, cheb_k, radius, features, laplacian, parameter_count, train, metrics, created, sha256, source]
            properties:
              name:
                type: string
              version:
                type: string
              degree:
                type: integer
              cheb_k:
                type: integer
              radius:
                type: number
              features:
                type: string
              laplacian:
                type: string
              hidden:
                type: integer
              layers:
                type: integer
              parameter_count:
                type: integer
              train: {}
              metrics: {}
              created:
                type: string
              sha256:
                type: string
              prior:
                type: string
              source:
                type: string
    ExampleList:
      type: object
      required: [examples]
      properties:
        examples:
          type: array
          items:
            type: object
            required: [name, description, points, source, request, viewer]
            properties:
              name:
                type: string
              description:
                type: string
              points:
                type: integer
              source:
                type: string
              request:
                type: string
                description: Where the ready request is (GET).
              viewer:
                type: string
                description: The viewer's address that opens it.
    Health:
      type: object
      required: [status]
      properties:
        status:
          const: ok
    Ready:
      type: object
      required: [status, models]
      properties:
        status:
          const: ready
        models:
          type: integer
