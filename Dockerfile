# syntax=docker/dockerfile:1
# The allocation service (`dcmrta serve`) as a container image.
#
#   docker build -t dcmrta .
#   docker run -p 8080:8080 -e DCMRTA_ADMIN_TOKEN=change-me dcmrta      # API page: http://localhost:8080/docs/
#   docker run -p 8080:8080 -e DATABASE_URL=postgres://user:pass@db/dcmrta dcmrta
#
# Builder and runtime are the same Debian release, so the binary's glibc matches. Either base can
# be replaced at build time (a mirror, a pinned digest, an image made locally from Debian's
# packages, as benches/container_check.sh does where no registry is reachable):
#   docker build --build-arg RUST_IMAGE=... --build-arg DEBIAN_IMAGE=... -t dcmrta .
ARG RUST_IMAGE=rust:1.95-bookworm
ARG DEBIAN_IMAGE=debian:bookworm-slim

FROM ${RUST_IMAGE} AS builder
WORKDIR /src
COPY . .
# Cache mounts keep the registry and the target directory between builds; the binary is copied
# out of the cached target directory because the mount is not part of the image.
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked --bin dcmrta \
 && cp target/release/dcmrta /usr/local/bin/dcmrta

FROM ${DEBIAN_IMAGE}
# curl only for the HEALTHCHECK; ca-certificates for TLS-terminating proxies' certificates.
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates curl \
 && rm -rf /var/lib/apt/lists/* \
 && groupadd --system --gid 10001 dcmrta \
 && useradd --system --uid 10001 --gid 10001 --home-dir /var/lib/dcmrta --create-home dcmrta
COPY --from=builder /usr/local/bin/dcmrta /usr/local/bin/dcmrta
# The migrations are compiled into the binary and applied at start; the SQL ships alongside
# for operators who want to read or apply it themselves.
COPY migrations /usr/share/dcmrta/migrations
# The shipped learned policies (`dcmrta/NAME`) are compiled into the binary; mount a directory
# and set DCMRTA_POLICIES_DIR to add or replace some.
USER dcmrta
WORKDIR /var/lib/dcmrta
# Inside the container the service must listen on all interfaces; the SQLite default lives on
# the volume. Set DATABASE_URL to a postgres:// URL to share layouts between replicas.
# `docker stop` waits 10 s before it kills: open WebSocket sessions get 5 of them to finish,
# which leaves time to flush the decision log (raise both together: `docker stop -t`).
ENV DCMRTA_LISTEN=0.0.0.0:8080 \
    DATABASE_URL=sqlite:///var/lib/dcmrta/dcmrta.db?mode=rwc \
    DCMRTA_DRAIN_SECS=5
VOLUME ["/var/lib/dcmrta"]
EXPOSE 8080
# SIGTERM stops the server gracefully: in-flight requests finish, WebSocket sessions answer what
# they have read and close (1001), the decision log is flushed.
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=10s --timeout=3s --start-period=10s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8080/healthz > /dev/null || exit 1
ENTRYPOINT ["dcmrta"]
CMD ["serve"]
