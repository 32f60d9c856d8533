# pargcn server image: a multi-stage build that caches the dependency layer, and a distroless,
# non-root runtime with the embedded default model.
#
#   docker build -f deploy/Dockerfile -t registry.example.com/pargcn:0.1.0 .
#   docker run -p 8080:8080 registry.example.com/pargcn:0.1.0
#
# Build context: the repository root (.dockerignore keeps target/ and the rest out).
# deploy/test.sh builds it for real and runs the compose file against it.

FROM rust:1.95-bookworm AS build
WORKDIR /src
# 1. Dependencies only (this layer is rebuilt only when Cargo.toml/Cargo.lock change): a dummy
#    crate with the real manifest, build script and protobuf schema.
COPY Cargo.toml Cargo.lock build.rs ./
# jemalloc's compiled-in options (src/allocator.rs).
COPY .cargo .cargo
COPY proto proto
RUN mkdir -p src && echo 'fn main() {}' > src/main.rs && echo '' > src/lib.rs \
    && cargo build --release --locked --bin pargcn \
    && rm -rf src target/release/pargcn* target/release/deps/pargcn-* \
       target/release/deps/libpargcn-* target/release/.fingerprint/pargcn-*
# 2. The crate itself. The dummy crate's fingerprints are gone (above): without that, cargo
#    would call the dummy lib fresh, since COPY keeps the sources' older modification times.
COPY src src
COPY models models
COPY assets assets
COPY openapi.yaml README.md ./
COPY deploy/models-dir deploy/models-dir
RUN cargo build --release --locked --bin pargcn \
    && strip target/release/pargcn

FROM gcr.io/distroless/cc-debian12:nonroot
COPY --from=build /src/target/release/pargcn /usr/local/bin/pargcn
# The model volume's mount point, owned by the non-root user, so that a fresh named volume
# (compose copies the image's directory into it) is writable by the training job.
COPY --from=build --chown=65532:65532 /src/deploy/models-dir /models
USER nonroot:nonroot
ENV PARGCN_ADDR=0.0.0.0:8080 \
    PARGCN_LOG=info
EXPOSE 8080
# Distroless has no shell or curl: the binary checks itself.
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s --retries=3 \
    CMD ["/usr/local/bin/pargcn", "healthcheck", "--addr", "127.0.0.1:8080"]
ENTRYPOINT ["/usr/local/bin/pargcn"]
CMD ["serve"]
