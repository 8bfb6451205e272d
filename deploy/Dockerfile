# phongrt's container image, for deploy/k8s/indexed-job.yaml: a build stage with the Rust toolchain,
# then a small runtime stage with the binary and the bundled scenes (models included).
#
#   docker build -f deploy/Dockerfile -t registry.example.com/phongrt:0.1.0 .
#   docker run --rm -v "$PWD/out:/data/out" registry.example.com/phongrt:0.1.0 \
#     batch /opt/phongrt/scenes -o /data/out
#
# Build context: the repository root (.dockerignore keeps target/ and out/ out of it).

FROM rust:1.88-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src src
# Cargo.toml names the bench and the examples; the manifest must find them even for a --bin build.
COPY benches benches
COPY examples examples
RUN cargo build --release --locked --bin phongrt

FROM debian:bookworm-slim
COPY --from=build /src/target/release/phongrt /usr/local/bin/phongrt
COPY scenes /opt/phongrt/scenes
# Any non-root user; the output volume must be writable by it (see the Job's fsGroup).
USER 65532:65532
WORKDIR /data
ENTRYPOINT ["phongrt"]
CMD ["--help"]
