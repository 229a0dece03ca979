#!/usr/bin/env bash
# facsim set-up for a fresh Debian/Ubuntu machine: installs what is missing, then runs one job.
#   bash .ci/setup.sh demo   # the main job (renders the demo into ./demo-out)
#   bash .ci/setup.sh test   # the test suite
set -euo pipefail
cd "$(dirname "$0")/.."
job="${1:-}"
case "$job" in demo|test) ;; *) echo "usage: bash .ci/setup.sh demo|test" >&2; exit 64 ;; esac

# --- Debian packages: Mesa's EGL/OpenGL (llvmpipe renders on the CPU), Python's venv, Node.js for the study
# client's npm packages, Chromium (the real browser); for the tests also PostgreSQL (the real server) --------
debs=(libegl1 libgl1 libgl1-mesa-dri)
python3 -c 'import venv, ensurepip' 2>/dev/null || debs+=(python3-venv)
command -v npm >/dev/null 2>&1 || debs+=(nodejs npm)
debs+=(chromium)   # the demo's simulated participants and the tests drive the real browser client
if [ "$job" = test ]; then
  command -v pg_ctlcluster >/dev/null 2>&1 || debs+=(postgresql)
fi
missing=()
for p in "${debs[@]}"; do dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p"); done
if [ "${#missing[@]}" -gt 0 ]; then
  sudo=""; [ "$(id -u)" -eq 0 ] || sudo="sudo"
  echo "facsim set-up: installing ${missing[*]}"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" </dev/null
fi

# --- the virtual environment and the Python dependencies ----------------------------------------------
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q --disable-pip-version-check --upgrade pip </dev/null
.venv/bin/python -m pip install -q --disable-pip-version-check -e '.[test]' </dev/null

# --- the study client: jsPsych 8 and its plugins, exactly as package-lock.json pins them -----------------
npm ci --prefix study/web --no-audit --no-fund --loglevel=error </dev/null >/dev/null

# --- for the tests: a running PostgreSQL cluster with a facsim role and database ------------------------
if [ "$job" = test ] && [ -z "${FACSIM_TEST_POSTGRES:-}" ]; then
  sudo=""; [ "$(id -u)" -eq 0 ] || sudo="sudo"
  cluster=$(pg_lsclusters -h 2>/dev/null | head -n1 || true)
  if [ -z "$cluster" ]; then
    ver=$(ls /usr/lib/postgresql | sort -V | tail -n1)
    $sudo pg_createcluster "$ver" main >/dev/null
    cluster=$(pg_lsclusters -h | head -n1)
  fi
  read -r pg_ver pg_name pg_port pg_status _ <<<"$cluster"
  [ "$pg_status" = online ] || $sudo pg_ctlcluster "$pg_ver" "$pg_name" start
  # from / : the postgres user may not enter the checkout's folder
  as_pg() { (cd / && if [ "$(id -u)" -eq 0 ]; then runuser -u postgres -- "$@"; else sudo -u postgres "$@"; fi); }
  as_pg psql -p "$pg_port" -qtAc "SELECT 1 FROM pg_roles WHERE rolname='facsim'" | grep -q 1 ||
    as_pg psql -p "$pg_port" -qc "CREATE ROLE facsim LOGIN SUPERUSER PASSWORD 'facsim-test'"
  as_pg psql -p "$pg_port" -qtAc "SELECT 1 FROM pg_database WHERE datname='facsim_test'" | grep -q 1 ||
    as_pg psql -p "$pg_port" -qc "CREATE DATABASE facsim_test OWNER facsim"
  export FACSIM_TEST_POSTGRES="postgresql://facsim:facsim-test@127.0.0.1:${pg_port}/facsim_test"
  export FACSIM_REQUIRE_POSTGRES=1
fi

export OPENBLAS_NUM_THREADS=1   # BLAS threads fight llvmpipe's on small machines
case "$job" in
  demo) exec .venv/bin/facsim demo -o demo-out ;;
  # one process: the browser tests time frames, which a second process rendering beside them would delay
  test) exec .venv/bin/python -m pytest -q -p no:cacheprovider ;;
esac
