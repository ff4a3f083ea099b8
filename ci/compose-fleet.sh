#!/usr/bin/env bash
# The compose fleet for real: build the image from the Dockerfile, run docker-compose.yml on a Docker
# engine from Debian's packages, judge the SITL's trace with `usvctl evaluate` (exit 1 unless every
# follower converged). Needs root and Debian's apt; reaches no image registry.
#
#   1. apt-get install docker.io debootstrap (Debian 12's dockerd 20.10); Compose v2 from trixie (common.sh)
#   2. dockerd in a private network namespace (nsenter --net), so no container touches the host's network
#   3. base image: debootstrap --variant=minbase bookworm + python3, imported as localhost/bookworm-py:base
#   4. wheelhouse of the project and its dependencies (pip wheel, on the host: same Python 3.11 as bookworm)
#   5. docker build --build-arg BASE=... PIP_NO_INDEX=1 PIP_FIND_LINKS=/src/wheels (offline install)
#   6. the fleet's secrets (compose run keys: a signing key per boat, a user and password per member), then
#      docker compose up; wait until the SITL has flown start + duration and exited; the SITL must have taken
#      signed frames only and the router must have enforced the fleet's access control
#   7. usvctl evaluate on the SITL's trace (mounted volume $CI_WORK/run)
#   8. always (trap): compose down, dockerd stopped by its pid, its mounts and the namespace removed
# Artifacts in $CI_WORK/run: sitl-trace.csv, compose.log, eval/ (metrics.json, trace.csv, figures).
set -euo pipefail
source "$(dirname "$0")/common.sh"
cd "$REPO"
PY=$(python_for_tools)

NETNS=usvctl-ci-$$
ENGINE=$CI_WORK/engine
EXEC_ROOT=/run/usvctl-ci-$$          # short: docker's unix sockets live below it
SOCK=$EXEC_ROOT/docker.sock
OUT=$CI_WORK/run
SECRETS=$CI_WORK/secrets
PROJECT=usvctl-ci
IMAGE=usvctl:ci
BASE_IMAGE=localhost/bookworm-py:base
EPOCH=1767225600                     # docker-compose.yml: the SITL's --epoch
RUN_TIMEOUT_S=${RUN_TIMEOUT_S:-300}  # the SITL flies 106 s of real time
export DOCKER_HOST=unix://$SOCK
export USVCTL_IMAGE=$IMAGE USVCTL_OUT=$OUT USVCTL_SECRETS=$SECRETS USVCTL_USER=10001:10001
DOCKERD_PID=

cleanup() {
  local rc=$?
  trap - EXIT INT TERM
  set +e
  if [ -n "$DOCKERD_PID" ] && kill -0 "$DOCKERD_PID" 2>/dev/null; then
    if [ -f "$OUT/compose.log" ] || docker compose -p "$PROJECT" ps -q >/dev/null 2>&1; then
      [ -s "$OUT/compose.log" ] || docker compose -p "$PROJECT" logs --no-color >"$OUT/compose.log" 2>&1
      log "compose down"
      docker compose -p "$PROJECT" down --volumes --remove-orphans --timeout 5 >/dev/null 2>&1
    fi
    log "stopping dockerd (pid $DOCKERD_PID)"
    kill -TERM "$DOCKERD_PID"
    for _ in $(seq 1 30); do kill -0 "$DOCKERD_PID" 2>/dev/null || break; sleep 1; done
    kill -0 "$DOCKERD_PID" 2>/dev/null && kill -KILL "$DOCKERD_PID"
    wait "$DOCKERD_PID" 2>/dev/null
  fi
  # anything dockerd left mounted below its roots (it shares the host's mount namespace)
  awk -v a="$ENGINE/" -v b="$EXEC_ROOT" '$2 ~ "^"a || $2 ~ "^"b {print $2}' /proc/self/mounts | sort -r |
    while read -r m; do umount -l "$m"; done
  rm -rf "$EXEC_ROOT"
  ip netns del "$NETNS" 2>/dev/null
  log "cleaned up (exit status $rc)"
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# -- 1. packages ------------------------------------------------------------------------------------
pkgs=()
command -v dockerd >/dev/null || pkgs+=(docker.io)
command -v debootstrap >/dev/null || pkgs+=(debootstrap)
command -v ip >/dev/null || pkgs+=(iproute2)
command -v nsenter >/dev/null || pkgs+=(util-linux)
if [ ${#pkgs[@]} -gt 0 ]; then
  log "apt-get install ${pkgs[*]}"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${pkgs[@]}" >/dev/null
fi
install_compose_plugin

# -- 2. dockerd in its own network namespace --------------------------------------------------------
log "dockerd in network namespace $NETNS"
ip netns add "$NETNS"
ip -n "$NETNS" link set lo up
mkdir -p "$ENGINE/data" "$EXEC_ROOT" "$OUT"
# its own config file, so that nothing lands in /etc/docker (dockerd 20.10 writes its key.json there)
printf '{"deprecated-key-path": "%s"}\n' "$ENGINE/key.json" >"$ENGINE/daemon.json"
nsenter --net="/run/netns/$NETNS" dockerd --data-root "$ENGINE/data" --exec-root "$EXEC_ROOT/exec" \
  --pidfile "$EXEC_ROOT/dockerd.pid" --config-file "$ENGINE/daemon.json" -H "unix://$SOCK" --default-ulimit nofile=20000:20000 \
  >"$CI_WORK/dockerd.log" 2>&1 &
DOCKERD_PID=$!
for _ in $(seq 1 60); do
  docker version >/dev/null 2>&1 && break
  kill -0 "$DOCKERD_PID" 2>/dev/null || { tail -20 "$CI_WORK/dockerd.log" >&2; exit 1; }
  sleep 0.5
done
docker version --format 'engine {{.Server.Version}}, client {{.Client.Version}}' >&2

# -- 3. base image ----------------------------------------------------------------------------------
if ! docker image inspect "$BASE_IMAGE" >/dev/null 2>&1; then
  rootfs=$CI_WORK/bookworm-rootfs
  if [ ! -x "$rootfs/usr/bin/python3" ]; then
    log "debootstrap bookworm (minbase + python3) into $rootfs"
    rm -rf "$rootfs"
    debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates bookworm "$rootfs" \
      http://deb.debian.org/debian >"$CI_WORK/debootstrap.log" 2>&1 || { tail -20 "$CI_WORK/debootstrap.log"; exit 1; }
    rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/*
  fi
  log "docker import $BASE_IMAGE"
  tar -C "$rootfs" -c . | docker import - "$BASE_IMAGE" >/dev/null
fi

# -- 4. build context with a wheelhouse -------------------------------------------------------------
CTX=$CI_WORK/context
rm -rf "$CTX" && mkdir -p "$CTX"
tar -C "$REPO" --exclude=./.git --exclude=./.venv --exclude=./runs --exclude='*.egg-info' \
  --exclude=__pycache__ --exclude=.pytest_cache --exclude=.hypothesis -c . | tar -C "$CTX" -x
img_py=$(docker run --rm "$BASE_IMAGE" python3 -c 'import sys; print("%d.%d" % sys.version_info[:2])')
host_py=$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
[ "$img_py" = "$host_py" ] || { echo "wheelhouse Python $host_py != image Python $img_py" >&2; exit 1; }
log "pip wheel: the project, its dependencies and its build backend into $CTX/wheels"
"$PY" -m pip wheel -q --disable-pip-version-check -w "$CTX/wheels" "$CTX" "setuptools>=68" wheel 2>&1 |
  grep -v "^WARNING: Location" >&2 || true
ls "$CTX"/wheels/usvctl-*.whl >/dev/null

# -- 5. image -----------------------------------------------------------------------------------------
log "docker build $IMAGE (BASE=$BASE_IMAGE, offline from the wheelhouse)"
DOCKER_BUILDKIT=0 docker build -q -t "$IMAGE" --build-arg BASE="$BASE_IMAGE" --build-arg PIP_NO_INDEX=1 \
  --build-arg PIP_FIND_LINKS=/src/wheels "$CTX" >"$CI_WORK/build.log" 2>&1 || { tail -30 "$CI_WORK/build.log"; exit 1; }
docker run --rm "$IMAGE" sh -c 'id -u; usvctl --help >/dev/null; usv-sitl --help >/dev/null' | grep -qx 10001
log "image $IMAGE: non-root (uid 10001), usvctl and usv-sitl run"

# -- 6. the fleet -------------------------------------------------------------------------------------
rm -rf "$OUT" "$SECRETS" && mkdir -p "$OUT" "$SECRETS" && chown 10001:10001 "$OUT" "$SECRETS"
log "docker compose run keys (a signing key per boat, a user and password per member)"
docker compose -p "$PROJECT" run --rm --no-deps keys >"$CI_WORK/keys.log" 2>&1 || { cat "$CI_WORK/keys.log" >&2; exit 1; }
if grep -rqE '^[0-9a-f]{64}$' "$CI_WORK/keys.log"; then echo "a key was printed" >&2; exit 1; fi
log "docker compose up (router + SITL + leader + boats 2-6)"
docker compose -p "$PROJECT" up -d --no-build --quiet-pull 2>&1 | tail -n 3 >&2
sitl=$(docker compose -p "$PROJECT" ps -q sitl)
log "flying: waiting for the SITL to reach start + duration and exit (timeout ${RUN_TIMEOUT_S}s)"
# in the background: a signal to this script then interrupts `wait` and runs the cleanup at once
timeout "$RUN_TIMEOUT_S" docker wait "$sitl" >"$CI_WORK/sitl.rc" &
if ! wait $!; then
  echo "the SITL did not finish within ${RUN_TIMEOUT_S}s" >&2
  exit 1
fi
sitl_rc=$(cat "$CI_WORK/sitl.rc")
docker compose -p "$PROJECT" ps -a --format '{{.Service}}: {{.State}} {{.Status}}' >&2
docker compose -p "$PROJECT" logs --no-color >"$OUT/compose.log" 2>&1
if [ "$sitl_rc" != 0 ]; then
  echo "the SITL exited with status $sitl_rc (see $OUT/compose.log)" >&2
  exit 1
fi
# a daemon or the leader that stopped more than 1 s before the SITL died during the run (after it, the
# daemons see their autopilot close the link and may exit: that is the end of the run, not a failure)
sitl_end=$(date -d "$(docker inspect -f '{{.State.FinishedAt}}' "$sitl")" +%s.%N)
dead=
for c in $(docker compose -p "$PROJECT" ps -aq); do
  read -r name status finished <<<"$(docker inspect -f '{{.Name}} {{.State.Status}} {{.State.FinishedAt}}' "$c")"
  [ "$c" != "$sitl" ] && [ "$status" = exited ] || continue
  end=$(date -d "$finished" +%s.%N)
  if awk -v a="$end" -v b="$sitl_end" 'BEGIN { exit !(a < b - 1) }'; then dead="$dead ${name#/}"; fi
done
if [ -n "$dead" ]; then
  echo "these services died during the run: $dead (see $OUT/compose.log)" >&2
  exit 1
fi

# every command the SITL took was signed with its boat's key, and the router enforced the access control
grep -q "router for fleet seed6 on tcp/0.0.0.0:7447, access control for 7 members" "$OUT/compose.log" ||
  { echo "the router did not enforce the fleet's access control (see $OUT/compose.log)" >&2; exit 1; }
last=$(grep -o 'usv-sitl t=.*' "$OUT/compose.log" | tail -1)
case "$last" in
  *signed_ok=*) ;;
  *) echo "the SITL took no signed frame: $last" >&2; exit 1 ;;
esac
if grep -qE 'unsigned_refused=|bad_signature=' <<<"$last"; then echo "the SITL refused frames: $last" >&2; exit 1; fi
log "signed MAVLink and bus identities: $last"

# -- 7. judge ----------------------------------------------------------------------------------------
log "usvctl evaluate"
"$PY" -m usvctl evaluate config/fleets/seed-6-compose.yaml --trace "$OUT/sitl-trace.csv" --epoch "$EPOCH" \
  --out "$OUT/eval"
log "compose fleet converged; artifacts in $OUT"
