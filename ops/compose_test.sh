#!/usr/bin/env bash
# The compose stack for real on this machine: build the images, bring up api, worker, worker-light,
# redis, postgres and flower, drive them through the API, kill a worker mid-fit, down + up, scale.
#   ops/compose_test.sh            (make compose-test; CI runs it with BODYATLAS_CI_COMPOSE=1)
# Needs a Docker engine (Debian: apt-get install docker.io docker-compose debootstrap; dockerd &).
# No image registry is needed: the base is debootstrap'ed from Debian's mirror (once), Redis,
# PostgreSQL and Flower come from Debian packages / the package index (ops/images/, ops/compose.test.yml).
# Env: BODYATLAS_PORT (host port of the API, 18000), COMPOSE_TEST_ROWS (ANSUR rows per sex, 3),
# COMPOSE_TEST_SCAN=0 (skip the scan), COMPOSE_TEST_KEEP=1 (leave the stack up), CA_BUNDLE, TORCH_WHEEL.
set -euo pipefail
cd "$(dirname "$0")/.."
say() { echo "compose-test: $*"; }
fail() { say "FAILED: $*"; exit 1; }
load() { cut -d' ' -f1-3 /proc/loadavg; }
t_now() { date +%s; }

command -v docker >/dev/null || fail "no docker CLI (apt-get install docker.io)"
docker info >/dev/null 2>&1 || fail "no Docker engine answers (start dockerd: dockerd --storage-driver overlay2 &)"
command -v docker-compose >/dev/null || fail "no docker-compose (apt-get install docker-compose)"
# BuildKit (secrets, bind mounts) from a CLI that has it built in: the engine's own (20.10) if the first has no buildx.
DOCKER=docker
if ! docker buildx version >/dev/null 2>&1; then
  [[ -x /usr/bin/docker ]] && DOCKER=/usr/bin/docker
fi
export DOCKER_BUILDKIT=1 COMPOSE_DOCKER_CLI_BUILD=1
PY=${PYTHON:-.venv/bin/python}
[[ -x $PY ]] || PY=python3
# The host-side helpers need PyYAML; the scan step also numpy, trimesh and anny (benchmarks/make_scans.py):
# in a clean clone without `make install`, point PYTHON at a venv that has them (or COMPOSE_TEST_SCAN=0).
need=yaml; [[ ${COMPOSE_TEST_SCAN:-1} == 0 ]] || need="yaml, numpy, trimesh, anny"
"$PY" -c "import $need" 2>/dev/null \
  || fail "$PY cannot import $need (make install, or PYTHON=/path/to/venv/bin/python, or COMPOSE_TEST_SCAN=0)"
PORT=${BODYATLAS_PORT:-18000}
export BODYATLAS_PORT=$PORT FLOWER_BASIC_AUTH=${FLOWER_BASIC_AUTH:-compose:test-$RANDOM$RANDOM}
CA_BUNDLE=${CA_BUNDLE:-/etc/ssl/certs/ca-certificates.crt}
# The image tag the compose file uses (bodyatlas:${BODYATLAS_VERSION}), the package's version.
export BODYATLAS_VERSION=${BODYATLAS_VERSION:-$("$PY" -c "import re; print(re.search(r'__version__ = \"([^\"]+)\"', open('backend/bodyatlas/__init__.py').read())[1])")}
IMAGE=bodyatlas:$BODYATLAS_VERSION
DC=(docker-compose -p bodyatlas-test -f docker-compose.yml -f ops/compose.test.yml)
URL=http://127.0.0.1:$PORT
STATE=$(mktemp -d)
# The PostgreSQL password: a random one in a secret file (readable by the postgres and bodyatlas users).
export BODYATLAS_PG_PASSWORD_FILE=$STATE/postgres_password
head -c 18 /dev/urandom | base64 | tr -d '/+=' > "$BODYATLAS_PG_PASSWORD_FILE"; chmod 644 "$BODYATLAS_PG_PASSWORD_FILE"
trap 'rm -rf "$STATE"; [[ ${COMPOSE_TEST_KEEP:-0} == 1 ]] || "${DC[@]}" down -v --remove-orphans >/dev/null 2>&1 || true' EXIT

# ---- images ----------------------------------------------------------------------------------
if ! docker image inspect bodyatlas-local/debian:bookworm >/dev/null 2>&1; then
  command -v debootstrap >/dev/null || fail "no debootstrap (apt-get install debootstrap)"
  say "base image: debootstrap bookworm (once)"
  t0=$(t_now); root=$(mktemp -d)
  debootstrap --variant=minbase bookworm "$root" http://deb.debian.org/debian >/dev/null
  tar -C "$root" -c . | docker import - bodyatlas-local/debian:bookworm >/dev/null
  rm -rf "$root"
  say "base image in $(( $(t_now) - t0 )) s (load $(load))"
fi
secret=()
[[ -s $CA_BUNDLE ]] && secret=(--secret "id=ca_bundle,src=$CA_BUNDLE")
build() { "$DOCKER" build -q "${secret[@]}" "$@" >/dev/null || fail "docker build $*"; }
# The torch 2.13.0 CPU wheel from pip's local wheel folder (pip config: find-links), else the index.
wheel=${TORCH_WHEEL:-$(ls /opt/wheels/torch-2.13.0*cp311*.whl 2>/dev/null | head -1 || true)}
if [[ -n $wheel && ! -e ops/wheels/$(basename "$wheel") ]]; then
  ln "$wheel" ops/wheels/ 2>/dev/null || cp "$wheel" ops/wheels/
fi
t0=$(t_now)
build -t bodyatlas-local/python:3.11-bookworm -f ops/images/python.Dockerfile ops/images
if ! docker image inspect bodyatlas-local/node:20-bookworm >/dev/null 2>&1; then
  # Node 20 as the host runs it (Debian's is 18, too old for the frontend's Vite)
  ctx=$(mktemp -d); cp ops/images/node.Dockerfile "$ctx/"
  (cd / && tar -cf "$ctx/nodejs.tar" usr/bin/node usr/bin/npm usr/bin/npx usr/lib/node_modules)
  build -t bodyatlas-local/node:20-bookworm -f "$ctx/node.Dockerfile" "$ctx"; rm -rf "$ctx"
fi
for svc in redis postgres flower; do
  tag=$("${DC[@]}" config | "$PY" -c "import sys, yaml; print(yaml.safe_load(sys.stdin)['services']['$svc']['image'])")
  build -t "$tag" -f "ops/images/$svc.Dockerfile" ops/images
done
t_base=$(( $(t_now) - t0 )); t0=$(t_now)
build -t $IMAGE --build-arg PYTHON_IMAGE=bodyatlas-local/python:3.11-bookworm \
  --build-arg NODE_IMAGE=bodyatlas-local/node:20-bookworm .
t_build=$(( $(t_now) - t0 ))
size=$(docker image inspect -f '{{.Size}}' $IMAGE | awk '{printf "%.2f GB", $1/1e9}')
say "images: base/services ${t_base} s, bodyatlas ${t_build} s ($size, load $(load))"
[[ $(docker run --rm $IMAGE id -u) != 0 ]] || fail "the image runs as root"

# ---- up --------------------------------------------------------------------------------------
wait_healthy() {  # every container of the project healthy (those with a check) within $1 s
  local deadline=$(( $(t_now) + $1 )) bad
  while (( $(t_now) < deadline )); do
    bad=$(docker ps -a --filter label=com.docker.compose.project=bodyatlas-test --format '{{.Names}} {{.Status}}' \
          | grep -v -E '\(healthy\)' | grep -v -E 'flower' || true)
    [[ -z $bad ]] && return 0
    sleep 3
  done
  docker ps -a --filter label=com.docker.compose.project=bodyatlas-test --format '{{.Names}} {{.Status}}'
  fail "not healthy in $1 s: $bad"
}
"${DC[@]}" down -v --remove-orphans >/dev/null 2>&1 || true
t0=$(t_now)
"${DC[@]}" up -d --no-build >/dev/null 2>&1 || { "${DC[@]}" up -d --no-build; fail "compose up"; }
wait_healthy 600
t_up=$(( $(t_now) - t0 ))
say "up and healthy (api, worker, worker-light, redis, postgres; flower running) in ${t_up} s (load $(load))"
"${DC[@]}" ps
# The compose file's limits reach the engine (mem_limit, cpus) and the app runs as its own user
for svc in api worker worker-light; do
  c=$("${DC[@]}" ps -q "$svc" | head -1)
  read -r mem cpu user < <(docker inspect -f '{{.HostConfig.Memory}} {{.HostConfig.NanoCpus}} {{.Config.User}}' "$c")
  (( mem > 0 && cpu > 0 )) || fail "$svc has no memory or CPU limit (memory $mem, nano-CPUs $cpu)"
  [[ $(docker exec "$c" id -u) != 0 ]] || fail "$svc runs as root"
  say "$svc: memory limit $(( mem / 1024 / 1024 )) MiB, $(awk "BEGIN {print $cpu / 1e9}") CPUs, user ${user:-?}"
done
curl -fsS -o /dev/null -u "$FLOWER_BASIC_AUTH" "http://127.0.0.1:5555/api/workers" \
  && say "flower answers behind its password" || say "flower did not answer on 127.0.0.1:5555"

KEY=$("${DC[@]}" exec -T api bodyatlas keys create --name compose-test --json \
      | "$PY" -c "import json, sys; print(json.load(sys.stdin)['token'])")
DRIVE=("$PY" ops/compose_drive.py --url "$URL" --key "$KEY")
curl -s -o /dev/null -w '%{http_code}' "$URL/api/v1/datasets" | grep -q 401 || fail "the API answers without a key"
# JSON log lines (BODYATLAS_LOG_FORMAT=json): the API's access line of that refusal
docker logs --tail 10 "$("${DC[@]}" ps -q api)" 2>&1 | "$PY" -c "
import json, sys
lines = [json.loads(l) for l in sys.stdin if l.startswith('{')]
assert any(l['logger'] == 'bodyatlas.api.access' and ' 401 ' in l['message'] and l['request_id'] for l in lines), lines
" || fail "the API's log lines are not JSON with a request id"

# ---- the pipeline ----------------------------------------------------------------------------
t0=$(t_now)
scan=(--scan); [[ ${COMPOSE_TEST_SCAN:-1} == 0 ]] && scan=()
"${DRIVE[@]}" pipeline --state "$STATE/state.json" --rows "${COMPOSE_TEST_ROWS:-3}" "${scan[@]}"
t_pipe=$(( $(t_now) - t0 ))
say "pipeline ${t_pipe} s (load $(load))"

# ---- a worker killed mid-fit -----------------------------------------------------------------
t0=$(t_now)
"${DRIVE[@]}" slow-job --state "$STATE/kill.json" --rows 12
ds=$("$PY" -c "import json; print(json.load(open('$STATE/kill.json'))['dataset'])")
"${DRIVE[@]}" wait-running --dataset "$ds" --timeout 300
cid=$("${DC[@]}" ps -q worker | head -1)
# The task the heavy worker (one process) is running, as the worker itself says: the same id twice 3 s apart
# is the batch mid-fit (a row's task waiting for that batch only passes through)
active() {
  docker exec "$cid" sh -c 'celery -A bodyatlas.worker.app:celery_app inspect active -d "celery@$HOSTNAME" --timeout 20 --json' \
    2>/dev/null | "$PY" -c "
import json, sys
text = sys.stdin.read()
replies = json.JSONDecoder().raw_decode(text[text.index('{'):])[0] if '{' in text else {}
print(' '.join(t['id'] for ts in replies.values() for t in ts))" || true
}
task=; prev=
for _ in $(seq 40); do
  now=$(active)
  if [[ -n $now && $now == "$prev" && $now != *' '* ]]; then task=$now; break; fi
  prev=$now; sleep 3
done
[[ -n $task ]] || fail "the heavy worker was not seen running one task for 3 s (celery inspect active: '${prev}')"
t_killed=$(t_now)
docker kill "$cid" >/dev/null
say "killed worker $(docker inspect -f '{{.Name}}' "$cid") running task $task"
sleep 3
[[ $(docker inspect -f '{{.State.Running}}' "$cid") == true ]] || docker start "$cid" >/dev/null
"${DRIVE[@]}" wait-dataset --dataset "$ds" --timeout 1200
# Redelivered: the task the killed worker was running (Redis gives an unacknowledged message back after the
# visibility timeout, under the same task id) is received again by a heavy worker after the kill.
for c in $("${DC[@]}" ps -q worker); do docker logs --since "$t_killed" "$c" 2>&1; done > "$STATE/after-kill.log"
if ! grep -q -F "[$task] received" "$STATE/after-kill.log"; then
  grep -F "${task%-*}" "$STATE/after-kill.log" | tail -20
  fail "the killed worker's task $task was not received again after the kill (its lines since the kill above)"
fi
t_kill=$(( $(t_now) - t0 ))
say "the killed worker's job was redelivered and finished: ${t_kill} s from upload"

# ---- down + up: the named volumes keep everything --------------------------------------------
t0=$(t_now)
"${DC[@]}" down >/dev/null 2>&1
"${DC[@]}" up -d --no-build >/dev/null 2>&1
wait_healthy 600
"${DRIVE[@]}" still-there --state "$STATE/state.json"
t_restart=$(( $(t_now) - t0 ))

# ---- two heavy workers -----------------------------------------------------------------------
if [[ ${COMPOSE_TEST_SCALE:-1} == 1 ]]; then
  t0=$(t_now)
  "${DC[@]}" up -d --no-build --no-recreate --scale worker=2 >/dev/null 2>&1
  wait_healthy 600
  a=$("${DRIVE[@]}" slow-job --state "$STATE/a.json" --rows 2 >/dev/null; "$PY" -c "import json; print(json.load(open('$STATE/a.json'))['dataset'])")
  b=$("${DRIVE[@]}" slow-job --state "$STATE/b.json" --rows 2 >/dev/null; "$PY" -c "import json; print(json.load(open('$STATE/b.json'))['dataset'])")
  "${DRIVE[@]}" wait-dataset --dataset "$a" --timeout 1200
  "${DRIVE[@]}" wait-dataset --dataset "$b" --timeout 1200
  busy=0
  for c in $("${DC[@]}" ps -q worker); do
    n=$(docker logs --since "${t0}" "$c" 2>&1 | grep -c 'succeeded in' || true)
    say "worker $(docker inspect -f '{{.Name}}' "$c"): $n tasks succeeded"
    (( n > 0 )) && busy=$((busy + 1))
  done
  (( busy == 2 )) || fail "scaled to 2 heavy workers but $busy took work"
  t_scale=$(( $(t_now) - t0 ))
  say "worker=2: both took work (${t_scale} s)"
fi

say "PASSED. times: base/services ${t_base} s, build ${t_build} s ($size), up ${t_up} s, pipeline ${t_pipe} s," \
    "kill+redelivery ${t_kill} s, down+up ${t_restart} s, worker=2 ${t_scale:-skipped} s; load $(load); commit $(git rev-parse --short HEAD)"
