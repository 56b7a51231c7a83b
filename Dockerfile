# pbf-server in a container: built with the official Rust image, run on Debian slim as the
# non-root user `pbf` (uid 10001). See docs/docker.md.
#
#   docker build -t pbf-server .
#   docker run -p 8080:8080 -v pbf-data:/data -e PBF_TOKEN pbf-server

# The toolchain the project is developed with (Cargo.toml's rust-version is the floor).
ARG RUST_VERSION=1.95

# ---- build ---------------------------------------------------------------------------------
FROM rust:${RUST_VERSION}-bookworm AS build
WORKDIR /src

# Dependencies first, in a layer that changes only with the manifests or Cargo.lock: build
# them against stub sources (every crate's root must exist, and the [[bench]] target, for the
# workspace to load).
COPY Cargo.toml Cargo.lock ./
COPY crates/pbf-sim/Cargo.toml crates/pbf-sim/
COPY crates/pbf-proto/Cargo.toml crates/pbf-proto/
COPY crates/pbf-record/Cargo.toml crates/pbf-record/
COPY crates/pbf-surface/Cargo.toml crates/pbf-surface/
COPY crates/pbf-validate/Cargo.toml crates/pbf-validate/
RUN mkdir -p src/server benches \
    && for c in crates/*/; do mkdir -p "$c/src" && touch "$c/src/lib.rs"; done \
    && echo 'fn main() {}' > src/main.rs \
    && touch src/server/lib.rs \
    && echo 'fn main() {}' > benches/solver.rs \
    && cargo build --release --locked \
    && rm -rf src benches crates/*/src

# The real sources, proto/ whose schemas and web/ whose viewer the server embeds. COPY keeps the
# files' own modification times, which may be older than the stubs' build: touch the crate
# roots so that cargo rebuilds the workspace instead of shipping the stubs.
COPY src ./src
COPY crates ./crates
COPY benches ./benches
COPY proto ./proto
COPY web ./web
RUN touch src/main.rs src/server/lib.rs crates/*/src/lib.rs \
    && cargo build --release --locked --bin pbf-server \
    && cp target/release/pbf-server /usr/local/bin/pbf-server

# ---- run -----------------------------------------------------------------------------------
FROM debian:bookworm-slim

# curl for the health check only.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends curl \
    && rm -rf /var/lib/apt/lists/*

# A fixed uid and gid, so that a bind-mounted /data can be chowned to them (10001:10001).
RUN groupadd --system --gid 10001 pbf \
    && useradd --system --uid 10001 --gid pbf --home-dir /data --no-create-home \
        --shell /usr/sbin/nologin pbf \
    && mkdir -p /data \
    && chown pbf:pbf /data

COPY --from=build /usr/local/bin/pbf-server /usr/local/bin/pbf-server

# Data lives in /data, the working directory: recordings are written to /data/recordings
# (the default --data-dir, ./recordings). A named volume starts with the image's /data, owned
# by pbf.
WORKDIR /data
VOLUME /data

# The server reads PBF_BIND (and PBF_TOKEN, PBF_NO_DEMO, PBF_MAX_*); listen on every interface
# of the container.
ENV PBF_BIND=0.0.0.0:8080
EXPOSE 8080

USER 10001:10001

# Shell form on purpose: the port follows PBF_BIND (sh expands ${PBF_BIND##*:}), so change the
# port there, not with --bind.
# hadolint ignore=DL3025
HEALTHCHECK --interval=30s --timeout=3s --start-period=10s --retries=3 \
    CMD curl -fsS "http://127.0.0.1:${PBF_BIND##*:}/healthz" || exit 1

# Exec form: pbf-server is PID 1 and gets SIGTERM itself (it closes viewers and stops runners).
ENTRYPOINT ["pbf-server"]
