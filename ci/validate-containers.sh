#!/usr/bin/env bash
# Offline checks of the container files (no Docker engine, no network once the tools are installed):
#   1. config/fleets/seed-6-compose.yaml is still seed-6.yaml's fleet (ci/compose_fleet_file.py --check)
#      and a valid usvctl fleet (usvctl check)
#   2. docker-compose.yml against the Compose Specification's JSON schema (check-jsonschema)
#   3. Dockerfile with hadolint, failing on warnings and errors
#   4. `docker compose config`: Compose v2 itself resolves the file (anchors, interpolation, depends_on)
set -euo pipefail
source "$(dirname "$0")/common.sh"
cd "$REPO"
PY=$(python_for_tools)

log "1/4 compose fleet file"
"$PY" ci/compose_fleet_file.py --check
"$PY" -m usvctl check config/fleets/seed-6-compose.yaml >/dev/null

install_lint_tools
log "2/4 docker-compose.yml against the compose-spec schema"
check-jsonschema --builtin-schema vendor.compose-spec docker-compose.yml

log "3/4 hadolint Dockerfile"
hadolint --failure-threshold warning Dockerfile
echo "hadolint: ok"

install_compose_plugin
log "4/4 docker compose config"
docker compose -f docker-compose.yml config -q
services=$(docker compose -f docker-compose.yml --profile setup config --services | sort | tr '\n' ' ')
expected="boat2 boat3 boat4 boat5 boat6 keys leader router sitl "
if [ "$services" != "$expected" ]; then
  echo "docker-compose.yml: services are '$services', expected '$expected'" >&2
  exit 1
fi
echo "docker compose config: ok ($services)"
log "container files valid"
