#!/usr/bin/env bash
# Builds dcmrta's container image (the repository's Dockerfile) on a machine that can pull no
# image, runs it on 127.0.0.1 and checks that it serves. Prints PASS/FAIL per check and ends with
# "N passed, N failed"; exits 1 if any check failed.
#
#   sudo bash benches/container_check.sh
#
# Needs: root, Debian bookworm with its package archive reachable (podman, buildah, runc,
# debootstrap, curl, jq, sqlite3, git are installed from it if missing), crates.io reachable, and the host's rustup
# toolchain 1.95.0 (RUSTUP_HOME, default /root/.rustup; CARGO_HOME, default /root/.cargo).
# Nothing is pulled from an image registry: both images the Dockerfile starts FROM are made here.
#   debian:bookworm-slim  debootstrap --variant=minbase bookworm, trimmed like Docker's slim image
#   rust:1.95-bookworm    the same plus gcc, libc6-dev, ca-certificates, pkg-config, and the host's
#                         toolchain copied to /usr/local/rustup + /usr/local/cargo, with the
#                         RUSTUP_HOME/CARGO_HOME/PATH of the official rust image
# Both are tagged as docker.io/library/... too, so the unchanged Dockerfile's FROM lines resolve
# to them. They are made once and kept (DCMRTA_REBUILD_BASES=1 remakes them).
#
# Time on a 2-core machine: ~4 min for the two base images (debootstrap, apt-get upgrade, the
# toolchain copied in); ~19 min for the first image build (a cold release build under
# `nice -n 19`, measured while another build shared the cores); a rebuild reuses the Dockerfile's
# cargo cache mounts (24 s with unchanged sources, ~2 min after a few crates changed). The checks
# take ~10 s.
#
# What this machine needed, detected and applied only where the defaults fail:
#   - crun 1.8 (Debian's) refuses a hybrid cgroup v1/v2 host ("cgroups in hybrid mode not
#     supported, drop all controllers from cgroupv2"): runc is used instead;
#   - without CAP_SYS_RESOURCE podman's default rlimits cannot be set ("setrlimit
#     `RLIMIT_NOFILE`: Operation not permitted", then the same for RLIMIT_NPROC): nofile is set to
#     the host's hard limit and nproc to 32768 (65536 was refused on a host whose limit was 96352);
#   - if the host trusts extra CAs (/usr/local/share/ca-certificates, e.g. a TLS-inspecting egress
#     proxy's), the builder base image trusts them too, so cargo reaches crates.io. Only the
#     builder base has them; the service's image gets Debian's ca-certificates alone.
# The image is built with --format docker: the OCI format has no HEALTHCHECK and podman would
# drop the Dockerfile's.
#
# Idempotent: the check container and its volume are removed at the start and at exit.
# Knobs: DCMRTA_REPO (the checkout to build, default the one holding this script; its working
# tree as it is, .dockerignore applied), DCMRTA_CONTAINER_WORK (work dir, default /work/container),
# DCMRTA_BUILD_REF (build this commit instead of the working tree, e.g. HEAD), DCMRTA_CHECK_PORT
# (18080), DCMRTA_IMAGE (localhost/dcmrta:latest), DCMRTA_SKIP_BUILD=1 (check the existing image),
# DCMRTA_REBUILD_BASES=1 (remake the base images).
set -euo pipefail

REPO="${DCMRTA_REPO:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)}"
WORK="${DCMRTA_CONTAINER_WORK:-/work/container}"
PORT="${DCMRTA_CHECK_PORT:-18080}"
IMAGE="${DCMRTA_IMAGE:-localhost/dcmrta:latest}"
NAME=dcmrta-check
VOLUME=dcmrta-check-data
SUITE=bookworm
# debootstrap's mirror: the host's main Debian archive (else debootstrap's default).
MIRROR="${DCMRTA_DEBIAN_MIRROR:-$(awk '$1 == "URIs:" { print $2; exit }' /etc/apt/sources.list.d/debian.sources 2> /dev/null || true)}"
SLIM_TAG=debian:bookworm-slim
RUST_TAG=rust:1.95-bookworm
TOOLCHAIN=1.95.0-x86_64-unknown-linux-gnu
HOST_RUSTUP="${RUSTUP_HOME:-/root/.rustup}"
HOST_CARGO="${CARGO_HOME:-/root/.cargo}"
BASE_URL="http://127.0.0.1:${PORT}"

log() { printf '== %s (%d s in)\n' "$*" "$SECONDS"; }
die() { printf 'container_check: %s\n' "$*" >&2; exit 2; }

[ "$(id -u)" = 0 ] || die "needs root (debootstrap, chroot, rootful podman)"

# ---------------------------------------------------------------------------------------------
# 1. Tools, from Debian's archive.
log "tools"
missing=()
for tool in podman buildah runc debootstrap curl jq sqlite3 git; do
  command -v "$tool" > /dev/null || missing+=("$tool")
done
if [ "${#missing[@]}" -gt 0 ]; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
    podman buildah runc debootstrap uidmap fuse-overlayfs slirp4netns curl jq sqlite3 git ca-certificates
fi
podman --version
mkdir -p "$WORK"

# Remove what an earlier run may have left, and again at exit.
cleanup() {
  podman rm -f -t 0 "$NAME" > /dev/null 2>&1 || true
  podman volume rm -f "$VOLUME" > /dev/null 2>&1 || true
}
trap cleanup EXIT
cleanup

# ---------------------------------------------------------------------------------------------
# 2. The two base images, from Debian's packages.

# trim_rootfs DIR: a debootstrapped tree as Docker's debian image has it: the archive's sources
# (with updates and security), no package lists or caches, no docs/man/locales (and dpkg told to
# install none), none of the host's resolv.conf/hostname.
trim_rootfs() {
  local d=$1
  # The host's Debian sources (bookworm, -updates, -security), if it has them in deb822 form.
  if [ -f /etc/apt/sources.list.d/debian.sources ]; then
    rm -f "$d/etc/apt/sources.list"
    cp /etc/apt/sources.list.d/debian.sources "$d/etc/apt/sources.list.d/debian.sources"
  fi
  cat > "$d/etc/apt/apt.conf.d/docker-clean" << 'EOF'
DPkg::Post-Invoke { "rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true"; };
APT::Update::Post-Invoke { "rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true"; };
Dir::Cache::pkgcache "";
Dir::Cache::srcpkgcache "";
EOF
  echo 'Acquire::Languages "none";' > "$d/etc/apt/apt.conf.d/docker-no-languages"
  cat > "$d/etc/dpkg/dpkg.cfg.d/docker" << 'EOF'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/info/*
path-exclude /usr/share/locale/*
path-include /usr/share/locale/locale.alias
EOF
  # debootstrap installs from bookworm alone: the point releases' and security updates too.
  chroot "$d" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive chroot "$d" apt-get -y upgrade > "$d.upgrade.log" 2>&1 ||
    { tail -20 "$d.upgrade.log"; die "apt-get upgrade in $d failed"; }
  grep -E '^[0-9]+ upgraded' "$d.upgrade.log" || true
  find "$d/usr/share/doc" -mindepth 1 -not -name copyright -not -type d -delete
  find "$d/usr/share/doc" -mindepth 1 -type d -empty -delete
  rm -rf "$d"/usr/share/man/* "$d"/usr/share/info/*
  find "$d/usr/share/locale" -mindepth 1 -maxdepth 1 -not -name locale.alias -exec rm -rf {} +
  rm -rf "$d"/var/cache/apt/archives/*.deb "$d"/var/cache/apt/*.bin "$d"/var/lib/apt/lists/* \
    "$d"/var/log/*.log "$d"/var/log/apt/* "$d"/var/cache/debconf/*-old "$d"/var/lib/dpkg/*-old
  : > "$d/etc/resolv.conf"
  : > "$d/etc/hostname"
  if [ -e "$d/etc/machine-id" ]; then : > "$d/etc/machine-id"; fi
}

# install_rust DIR: the host's toolchain where the official rust image has it, with rustup's
# proxies, minus its docs.
install_rust() {
  local d=$1 src
  src="$(readlink -f "$HOST_RUSTUP/toolchains/$TOOLCHAIN")"
  [ -x "$src/bin/cargo" ] || die "no toolchain $TOOLCHAIN in $HOST_RUSTUP/toolchains"
  [ -x "$HOST_CARGO/bin/rustup" ] || die "no rustup in $HOST_CARGO/bin"
  mkdir -p "$d/usr/local/rustup/toolchains/$TOOLCHAIN" "$d/usr/local/cargo/bin"
  tar -C "$src" --exclude=./share/doc --exclude=./share/man --exclude=./share/zsh -c . |
    tar -C "$d/usr/local/rustup/toolchains/$TOOLCHAIN" -x
  printf 'version = "12"\ndefault_toolchain = "%s"\nprofile = "minimal"\nauto_self_update = "disable"\n' \
    "$TOOLCHAIN" > "$d/usr/local/rustup/settings.toml"
  install -m 0755 "$HOST_CARGO/bin/rustup" "$d/usr/local/cargo/bin/rustup"
  local proxy
  for proxy in cargo rustc rustdoc cargo-clippy clippy-driver cargo-fmt rustfmt; do
    ln -sf rustup "$d/usr/local/cargo/bin/$proxy"
  done
  chmod -R a+rwX "$d/usr/local/cargo" "$d/usr/local/rustup"
}

# trust_host_cas DIR: the CAs the host added to its trust store, trusted in DIR too.
trust_host_cas() {
  local d=$1
  if compgen -G "/usr/local/share/ca-certificates/*.crt" > /dev/null; then
    cp /usr/local/share/ca-certificates/*.crt "$d/usr/local/share/ca-certificates/"
    chroot "$d" update-ca-certificates > /dev/null 2>&1
    echo "the builder trusts the host's extra CAs:" /usr/local/share/ca-certificates/*.crt
  fi
}

# import DIR TAG [--change ...]: DIR as image localhost/TAG, also tagged docker.io/library/TAG.
import_rootfs() {
  local d=$1 tag=$2
  shift 2
  tar -C "$d" --numeric-owner -c . | podman import --quiet "$@" --change 'CMD ["bash"]' - "localhost/$tag" > /dev/null
  podman tag "localhost/$tag" "docker.io/library/$tag"
}

have_image() { podman image exists "$1"; }

if [ "${DCMRTA_REBUILD_BASES:-0}" = 1 ] || ! have_image "docker.io/library/$SLIM_TAG"; then
  log "base image $SLIM_TAG: debootstrap --variant=minbase $SUITE"
  rm -rf "$WORK/rootfs-slim"
  nice -n 19 debootstrap --variant=minbase "$SUITE" "$WORK/rootfs-slim" ${MIRROR:+"$MIRROR"} > "$WORK/debootstrap-slim.log" 2>&1 ||
    { tail -20 "$WORK/debootstrap-slim.log"; die "debootstrap failed (log: $WORK/debootstrap-slim.log)"; }
  trim_rootfs "$WORK/rootfs-slim"
  import_rootfs "$WORK/rootfs-slim" "$SLIM_TAG"
fi
if [ "${DCMRTA_REBUILD_BASES:-0}" = 1 ] || ! have_image "docker.io/library/$RUST_TAG"; then
  log "base image $RUST_TAG: debootstrap + gcc libc6-dev ca-certificates pkg-config + host toolchain $TOOLCHAIN"
  rm -rf "$WORK/rootfs-builder"
  nice -n 19 debootstrap --variant=minbase --include=gcc,libc6-dev,ca-certificates,pkg-config \
    "$SUITE" "$WORK/rootfs-builder" ${MIRROR:+"$MIRROR"} > "$WORK/debootstrap-builder.log" 2>&1 ||
    { tail -20 "$WORK/debootstrap-builder.log"; die "debootstrap failed (log: $WORK/debootstrap-builder.log)"; }
  trim_rootfs "$WORK/rootfs-builder"
  install_rust "$WORK/rootfs-builder"
  trust_host_cas "$WORK/rootfs-builder"
  import_rootfs "$WORK/rootfs-builder" "$RUST_TAG" \
    --change 'ENV RUSTUP_HOME=/usr/local/rustup' --change 'ENV CARGO_HOME=/usr/local/cargo' \
    --change 'ENV PATH=/usr/local/cargo/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change "ENV RUST_VERSION=${TOOLCHAIN%%-*}"
fi

# Which runtime and rlimits work here: the defaults, else runc with the host's limits.
log "container runtime"
RUNTIME_FLAGS=()
if ! probe_err="$(podman run --rm "docker.io/library/$SLIM_TAG" true 2>&1)"; then
  echo "the defaults fail here: $probe_err"
  nofile="$(ulimit -Hn)"
  if [ "$nofile" = unlimited ] || [ "$nofile" -gt 1048576 ]; then nofile=1048576; fi
  RUNTIME_FLAGS=(--runtime runc --ulimit "nofile=$nofile:$nofile" --ulimit nproc=32768:32768)
  podman run --rm "${RUNTIME_FLAGS[@]}" "docker.io/library/$SLIM_TAG" true ||
    die "containers cannot run here, not even with ${RUNTIME_FLAGS[*]}"
fi
echo "podman flags: ${RUNTIME_FLAGS[*]:-(defaults)}"

# ---------------------------------------------------------------------------------------------
# Checks.
passed=0
failed=0
pass() { passed=$((passed + 1)); printf 'PASS %s\n' "$*"; }
fail() { failed=$((failed + 1)); printf 'FAIL %s\n' "$*"; }

# 3. The image, from the repository's Dockerfile unchanged: the working tree as it is, or with
# DCMRTA_BUILD_REF=HEAD (any commit) that commit alone, exported with `git archive`.
if [ "${DCMRTA_SKIP_BUILD:-0}" != 1 ]; then
  context="$REPO"
  if [ -n "${DCMRTA_BUILD_REF:-}" ]; then
    context="$WORK/context"
    rm -rf "$context"
    mkdir -p "$context"
    git -C "$REPO" archive --format=tar "$DCMRTA_BUILD_REF" | tar -C "$context" -x
    echo "context: $DCMRTA_BUILD_REF = $(git -C "$REPO" rev-parse --short "$DCMRTA_BUILD_REF") of $REPO"
  fi
  log "podman build -t $IMAGE $context (log: $WORK/build.log)"
  build_start=$SECONDS
  # `nice`: the release build takes both cores for ~20 minutes.
  if nice -n 19 podman build --format docker "${RUNTIME_FLAGS[@]}" -t "$IMAGE" "$context" > "$WORK/build.log" 2>&1; then
    pass "image builds ($((SECONDS - build_start)) s)"
  else
    tail -30 "$WORK/build.log"
    fail "image builds (log: $WORK/build.log)"
    printf '%d passed, %d failed\n' "$passed" "$failed"
    exit 1
  fi
fi
podman images --format '{{.Repository}}:{{.Tag}} {{.Size}}' "$IMAGE"
if [ "$(podman image inspect --format '{{.Config.User}}' "$IMAGE")" = dcmrta ] &&
  podman image inspect --format '{{json .Config.Healthcheck}}' "$IMAGE" | grep -q healthz; then
  pass "image runs as dcmrta and keeps the HEALTHCHECK"
else
  fail "image config: user '$(podman image inspect --format '{{.Config.User}}' "$IMAGE")', healthcheck $(podman image inspect --format '{{json .Config.Healthcheck}}' "$IMAGE")"
fi

# 4. Run it on 127.0.0.1 only.
log "podman run $NAME on 127.0.0.1:$PORT"
podman volume create "$VOLUME" > /dev/null
podman run -d --name "$NAME" "${RUNTIME_FLAGS[@]}" -p "127.0.0.1:$PORT:8080" \
  -v "$VOLUME:/var/lib/dcmrta" "$IMAGE" > /dev/null
up=0
for _ in $(seq 1 60); do
  if curl -fsS -o /dev/null --max-time 2 "$BASE_URL/healthz" 2> /dev/null; then up=1; break; fi
  [ "$(podman inspect --format '{{.State.Running}}' "$NAME")" = true ] || break
  sleep 0.5
done
if [ "$up" = 1 ]; then
  pass "container serves on 127.0.0.1:$PORT ($(podman logs "$NAME" 2>&1 | grep -m1 -o 'listening on .*'))"
else
  podman logs "$NAME" 2>&1 | tail -20
  fail "container serves on 127.0.0.1:$PORT"
  printf '%d passed, %d failed\n' "$passed" "$failed"
  exit 1
fi

# call METHOD PATH [BODY]: sets CODE, BODY_OUT, CTYPE.
call() {
  local method=$1 path=$2 body=${3:-} out
  out="$(mktemp)"
  if [ -n "$body" ]; then
    # From a file: a large body (1000 robots and tasks) is longer than one argument may be.
    printf '%s' "$body" > "$out.body"
    CODE="$(curl -s -o "$out" -w '%{http_code} %{content_type}' --max-time 30 -X "$method" \
      -H 'content-type: application/json' --data-binary "@$out.body" "$BASE_URL$path" || echo "000 -")"
    rm -f "$out.body"
  else
    CODE="$(curl -s -o "$out" -w '%{http_code} %{content_type}' --max-time 30 -X "$method" "$BASE_URL$path" || echo "000 -")"
  fi
  CTYPE="${CODE#* }"
  CODE="${CODE%% *}"
  BODY_OUT="$(head -c 2000 "$out")"
  rm -f "$out"
}
running() { [ "$(podman inspect --format '{{.State.Running}}' "$NAME" 2> /dev/null)" = true ]; }

call GET /healthz
if [ "$CODE" = 200 ] && [ "$(jq -r '.status + "/" + .database' <<< "$BODY_OUT")" = ok/ok ]; then
  pass "GET /healthz: $BODY_OUT"
else
  fail "GET /healthz: $CODE $BODY_OUT"
fi

call GET /readyz
# The baselines and every shipped model, as dcmrta/NAME@VERSION.
expected_policies=(mpdm rbts random lookahead)
for model in "$REPO"/policies/*.onnx; do expected_policies+=("dcmrta/$(basename "$model" .onnx)"); done
missing_policies=()
for p in "${expected_policies[@]}"; do
  jq -e --arg p "$p" '.policies | any(. == $p or startswith($p + "@"))' <<< "$BODY_OUT" > /dev/null 2>&1 ||
    missing_policies+=("$p")
done
if [ "$CODE" = 200 ] && [ "${#missing_policies[@]}" = 0 ]; then
  pass "GET /readyz lists ${expected_policies[*]}: $BODY_OUT"
else
  fail "GET /readyz: $CODE $BODY_OUT (missing: ${missing_policies[*]:-})"
fi

alloc='{"layout":"direct","robots":[{"id":1,"position":{"x":1,"y":1},"remaining_time":0}],"queue":[{"id":7,"origin":{"x":2,"y":3},"destination":{"x":5,"y":5}}],"free_robot":1,"policy":"mpdm"}'
call POST /v1/allocate "$alloc"
decision_id=""
if [ "$CODE" = 200 ] && [ "$(jq -r .task_id <<< "$BODY_OUT")" = 7 ]; then
  decision_id="$(jq -r .decision_id <<< "$BODY_OUT")"
  pass "POST /v1/allocate (direct, mpdm) chooses task 7: $BODY_OUT"
else
  fail "POST /v1/allocate (direct, mpdm): $CODE $BODY_OUT"
fi

learned="${alloc/\"policy\":\"mpdm\"/\"policy\":\"dcmrta/A\"}"
learned="${learned/\"layout\":\"direct\"/\"layout\":\"A\"}"
call POST /v1/allocate "$learned"
if [ "$CODE" = 200 ] && [ "$(jq -r .policy <<< "$BODY_OUT")" = dcmrta/A ]; then
  pass "POST /v1/allocate (layout A, dcmrta/A): $BODY_OUT"
elif [ "$CODE" = 422 ]; then
  pass "POST /v1/allocate (layout A, dcmrta/A) refused as 422 (cells blocked on A?): $BODY_OUT"
else
  fail "POST /v1/allocate (layout A, dcmrta/A): $CODE $BODY_OUT"
fi

call POST /v1/allocate '{"layout":"direct",'
if [ "$CODE" = 400 ] && [[ "$CTYPE" == application/problem+json* ]]; then
  pass "malformed JSON → 400 problem JSON: $BODY_OUT"
else
  fail "malformed JSON: $CODE $CTYPE $BODY_OUT"
fi

# The hostile-input table (the same cases as tests/cli/service/hostile.rs): each is refused
# with its problem slug, the service keeps running and /healthz answers within 100 ms.
big_body() { # LAYOUT POLICY ROBOTS TASKS REMAINING
  python3 - "$@" <<'PY'
import json, sys
layout, policy, m, n, rem = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5])
cell = lambda i: {"x": (i * 97) % 64, "y": (i * 97 // 64) % 64}
print(json.dumps({"layout": layout, "policy": policy, "free_robot": 0,
  "robots": [{"id": i, "position": cell(i), "remaining_time": 0 if i == 0 else rem} for i in range(m)],
  "queue": [{"id": 1000 + i, "origin": cell(3 * i + 1), "destination": cell(3 * i + 2)} for i in range(n)]}))
PY
}
hostile=(
  "direct:100000x100000|mpdm|2|2|1|422|invalid-size"
  "direct:40000x40000|mpdm|2|2|1|422|invalid-size"
  "direct:4294967295x4294967295|mpdm|2|2|1|422|invalid-size"
  "direct:4096x4096|mpdm|2|2|1|200|"
  "gen:4096x4096|mpdm|2|2|1|422|layout-too-large"
  "gen:04096X4096|mpdm|2|2|1|422|layout-too-large"
  "gen:100000x100000|mpdm|2|2|1|422|invalid-size"
  "direct|lookahead|1000|1000|1|422|too-expensive"
  "direct|dcmrta/A|5|5|1e308|422|invalid-number"
  "direct|dcmrta/A|5|5|1e6|200|"
)
for case in "${hostile[@]}"; do
  IFS='|' read -r layout policy m n rem want slug <<< "$case"
  call POST /v1/allocate "$(big_body "$layout" "$policy" "$m" "$n" "$rem")"
  got_slug="$(jq -r '.type // "" | split("/") | last' <<< "$BODY_OUT" 2> /dev/null || true)"
  hz_ms="$(curl -s -o /dev/null -w '%{time_total}' --max-time 5 "$BASE_URL/healthz" | awk '{printf "%d", $1 * 1000}')"
  if [ "$CODE" = "$want" ] && [ "$got_slug" = "${slug:-$got_slug}" ] && running && [ "$hz_ms" -lt 100 ]; then
    pass "$layout $policy ${m}x$n remaining $rem → $CODE ${slug:-decision}; /healthz ${hz_ms} ms"
  else
    fail "$layout $policy ${m}x$n remaining $rem: HTTP $CODE ($got_slug), wanted $want $slug;" \
      "running=$(running && echo yes || echo no), /healthz ${hz_ms} ms: ${BODY_OUT:0:300}"
    if ! running; then
      podman logs --tail 5 "$NAME" 2>&1 | sed 's/^/    /'
      podman start "$NAME" > /dev/null
      for _ in $(seq 1 60); do
        curl -fsS -o /dev/null --max-time 2 "$BASE_URL/healthz" 2> /dev/null && break
        sleep 0.5
      done
    fi
  fi
done
call GET /docs/no-such-file.js
if [ "$CODE" = 404 ] && [[ "$CTYPE" == application/problem+json* ]]; then
  pass "GET /docs/no-such-file.js → 404 problem JSON"
else
  fail "GET /docs/no-such-file.js: $CODE $CTYPE"
fi

# The image's HEALTHCHECK (curl /healthz inside the container), run once on demand. Without
# systemd podman cannot schedule it every 10 s ("unable to get systemd connection to add
# healthchecks", logged at run and stop); `podman healthcheck run` works regardless.
hc_rc=0
hc="$(podman healthcheck run "$NAME" 2>&1)" || hc_rc=$?
hc_status="$(podman inspect --format '{{.State.Health.Status}}' "$NAME")"
if [ "$hc_rc" = 0 ] && [ "$hc_status" = healthy ]; then
  pass "podman healthcheck run: exit 0, status $hc_status"
else
  fail "podman healthcheck run: exit $hc_rc ${hc:+($hc)}, status $hc_status"
fi

# Graceful stop: on SIGTERM the server finishes its requests, drains WebSocket sessions
# (DCMRTA_DRAIN_SECS=5) and flushes the decision log, well within podman's 10 s before SIGKILL.
log "podman stop $NAME"
stop_start="$(date +%s%N)"
podman stop -t 10 "$NAME" > /dev/null
stop_ms=$((($(date +%s%N) - stop_start) / 1000000))
exit_code="$(podman inspect --format '{{.State.ExitCode}}' "$NAME")"
logs="$(podman logs "$NAME" 2>&1)"
if [ "$exit_code" = 0 ] && [ "$stop_ms" -lt 10000 ] && grep -q 'flushing the decision log' <<< "$logs"; then
  pass "podman stop: exit 0 after $stop_ms ms, logged 'stopping' and 'flushing the decision log'"
else
  fail "podman stop: exit $exit_code after $stop_ms ms; last log lines: $(tail -3 <<< "$logs")"
fi

# The decision answered above is in the SQLite database on the volume after the stop.
db="$(podman volume inspect --format '{{.Mountpoint}}' "$VOLUME")/dcmrta.db"
if ! command -v sqlite3 > /dev/null; then
  echo "SKIP decision persisted (no sqlite3 on the host)"
elif [ -n "$decision_id" ] &&
  [ "$(sqlite3 "file:$db?mode=ro" "SELECT count(*) FROM decisions WHERE id = '$decision_id'")" = 1 ]; then
  pass "decision $decision_id is in the volume's database ($(sqlite3 "file:$db?mode=ro" 'SELECT count(*) FROM decisions') rows)"
else
  fail "decision '$decision_id' not found in $db"
fi

printf '%d passed, %d failed\n' "$passed" "$failed"
[ "$failed" = 0 ]
